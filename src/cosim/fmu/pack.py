"""One FMU put together: its sources/ folder, modelDescription.xml, documentation, a binary
per platform and the reference result, zipped and written in place atomically."""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from collections.abc import Iterable
from pathlib import Path

from cosim.data.output import OutputError, atomic_write
from cosim.fmu.declaration import ModelDeclaration, source_files
from cosim.fmu.generate import (
    c_sources,
    cmake_lists,
    documentation_html,
    model_description,
    variables_c,
    variables_h,
)
from cosim.fmu.reference import LS_REF, write_reference
from cosim.fmu.toolchains import TOOLCHAINS, BuildError, compile_binary


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``path`` through a uniquely named temporary file (:func:`atomic_write`), so that
    concurrent builds into one folder never see a partial file."""
    try:
        atomic_write(path, lambda fh: fh.write(data), binary=True, what="")
    except OutputError as exc:
        raise BuildError(str(exc)) from None


def write_sources(decl: ModelDeclaration, guid: str, dest: Path) -> list[Path]:
    """Write the complete, flat sources/ folder of one FMU into ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    # The same hand-written files the GUID is computed from (declaration.source_files).
    files = [Path(shutil.copy2(src, dest / src.name)) for src in source_files(decl.folder)]
    (dest / "variables.h").write_text(variables_h(decl, guid))
    (dest / "variables.c").write_text(variables_c(decl))
    (dest / "CMakeLists.txt").write_text(cmake_lists(decl))
    files += [dest / "variables.h", dest / "variables.c", dest / "CMakeLists.txt"]
    return files


def build_one(decl: ModelDeclaration, guid: str, fmu: Path, platforms: Iterable[str]) -> None:
    """Build ``decl``'s FMU for ``platforms`` into ``fmu``: staged in a temporary folder,
    zipped once to run its reference, again with the reference inside."""
    with tempfile.TemporaryDirectory(prefix=f"cosim-{decl.name}-") as tmp:
        root = Path(tmp) / "fmu"
        srcdir = root / "sources"
        write_sources(decl, guid, srcdir)
        (root / "modelDescription.xml").write_text(model_description(decl, guid))
        (root / "documentation").mkdir()
        (root / "documentation" / "index.html").write_text(documentation_html(decl))
        for p in platforms:
            compile_binary(srcdir, c_sources(decl), root / "binaries" / p
                           / f"{decl.identifier}{TOOLCHAINS[p].suffix}", p)
        staged = Path(tmp) / fmu.name
        zip_tree(root, staged)
        ref = root / LS_REF
        ref.mkdir(parents=True)
        write_reference(decl, staged, ref)
        zip_tree(root, staged)
        write_atomic(fmu, staged.read_bytes())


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

