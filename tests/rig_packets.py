"""The datagrams a rig sends for given samples (the bridge tests' input)."""

from __future__ import annotations

import numpy as np

from cosim.hil.protocol import Sample, encode_sample


def packets(samples: np.ndarray, stream: int) -> list[bytes]:
    """One datagram per sample row, the first one marking the start of the stream."""
    return [encode_sample(Sample(k, *map(float, row), start=k == 0, stream=stream))
            for k, row in enumerate(samples.tolist())]
