"""One FMU put together: its sources/ folder, modelDescription.xml, documentation, a binary
per platform and the reference result, zipped and written in place atomically.

An FMI 3.0 FMU (``fmi=3``) is made from the same declaration: its modelDescription.xml
(:func:`~cosim.fmu.generate.model_description3`), the FMI 3.0 layer and headers besides the
FMI 2.0 ones in sources/, with sources/buildDescription.xml, and its binaries in the FMI 3.0
platform folders (:func:`~cosim.fmu.toolchains.binary_folder`)."""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from collections.abc import Iterable
from pathlib import Path

from cosim.fmu.cache import write_atomic
from cosim.fmu.declaration import ModelDeclaration, source_files
from cosim.fmu.documentation import documentation_html
from cosim.fmu.fmi3 import build_description, model_description3, variables3_h
from cosim.fmu.generate import c_sources, cmake_lists, model_description, variables_c, variables_h
from cosim.fmu.reference import LS_REF, write_reference
from cosim.fmu.toolchains import TOOLCHAINS, binary_folder, compile_binary


def write_sources(decl: ModelDeclaration, guid: str, dest: Path, fmi: int = 2) -> list[Path]:
    """Write the complete, flat sources/ folder of one FMU (FMI ``fmi``.0) into ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    # The hand-written files the GUID is computed from (declaration.source_files), and for
    # FMI 3.0 its layer and headers.
    files = [Path(shutil.copy2(src, dest / src.name))
             for src in source_files(decl.folder, fmi)]
    generated = {"variables.h": variables_h(decl, guid), "variables.c": variables_c(decl),
                 "CMakeLists.txt": cmake_lists(decl, fmi)}
    if fmi == 3:
        generated["variables3.h"] = variables3_h(decl)
        generated["buildDescription.xml"] = build_description(decl)
    for name, text in generated.items():
        (dest / name).write_text(text)
        files.append(dest / name)
    return files


def build_one(decl: ModelDeclaration, guid: str, fmu: Path, platforms: Iterable[str],
              fmi: int = 2) -> None:
    """Build ``decl``'s FMI ``fmi``.0 FMU for ``platforms`` into ``fmu``: staged in a
    temporary folder, zipped once to run its reference, again with the reference inside."""
    describe = model_description if fmi == 2 else model_description3
    with tempfile.TemporaryDirectory(prefix=f"cosim-{decl.name}-") as tmp:
        root = Path(tmp) / "fmu"
        srcdir = root / "sources"
        write_sources(decl, guid, srcdir, fmi)
        (root / "modelDescription.xml").write_text(describe(decl, guid))
        (root / "documentation").mkdir()
        (root / "documentation" / "index.html").write_text(documentation_html(decl, fmi))
        for p in platforms:
            compile_binary(srcdir, c_sources(decl, fmi), root / "binaries"
                           / binary_folder(p, fmi) / f"{decl.identifier}{TOOLCHAINS[p].suffix}",
                           p)
        staged = Path(tmp) / fmu.name
        zip_tree(root, staged)
        ref = root / LS_REF
        ref.mkdir(parents=True)
        write_reference(decl, staged, ref)
        zip_tree(root, staged)
        write_atomic(fmu, staged.read_bytes())


def build_one3(decl: ModelDeclaration, guid: str, fmu: Path, platforms: Iterable[str]) -> None:
    """:func:`build_one` of the FMI 3.0 FMU."""
    build_one(decl, guid, fmu, platforms, fmi=3)


def zip_tree(root: Path, target: Path) -> None:
    """Zip the files under ``root`` into ``target``, sorted, with fixed dates and modes (the
    same files make the same bytes)."""
    if target.exists():
        target.unlink()
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(root.rglob("*")):
            if f.is_file():
                info = zipfile.ZipInfo(f.relative_to(root).as_posix(), (1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                z.writestr(info, f.read_bytes())

