"""Teacher state as data: batched arrays in memory, plain JSON at rest.

In memory a state is a ``BatchState``: a dict of numpy arrays that share a leading
batch axis (one entry per student), which is what lets one code path serve the
daemon (a batch of one) and the benchmarks (thousands of students at once).

At rest a single student's state is JSON: scalars stay JSON numbers and booleans;
arrays become ``{"dtype", "shape", "data"}`` with ``data`` a list when small and
base64 of the little-endian bytes when large (particle sets). Never a pickle. The
encoding carries ``STATE_FORMAT``; a document of another format is refused.
"""

from __future__ import annotations

import base64
from typing import Any

import numpy as np

STATE_FORMAT = 1
_INLINE_MAX = 64
_DTYPES = {"bool", "int8", "int32", "int64", "float32", "float64"}

BatchState = dict[str, np.ndarray]


class StateFormatError(ValueError):
    """A stored state that this version cannot read."""


def _encode(value: np.ndarray) -> Any:
    if value.ndim == 0:
        return value.item()
    dtype = value.dtype.name
    if dtype not in _DTYPES:
        raise TypeError(f"state arrays must be one of {sorted(_DTYPES)}, not {dtype}")
    if value.size <= _INLINE_MAX:
        return {"dtype": dtype, "shape": list(value.shape), "data": value.ravel().tolist()}
    raw = np.ascontiguousarray(value, dtype=value.dtype.newbyteorder("<")).tobytes()
    return {"dtype": dtype, "shape": list(value.shape), "b64": base64.b64encode(raw).decode("ascii")}


def _decode(value: Any) -> np.ndarray:
    if isinstance(value, bool):
        return np.array(value, dtype=bool)
    if isinstance(value, int):
        return np.array(value, dtype=np.int64)
    if isinstance(value, float):
        return np.array(value, dtype=np.float64)
    if isinstance(value, dict) and value.get("dtype") in _DTYPES:
        dtype = np.dtype(value["dtype"])
        shape = tuple(value["shape"])
        if "b64" in value:
            arr = np.frombuffer(base64.b64decode(value["b64"]), dtype=dtype.newbyteorder("<"))
            return arr.astype(dtype).reshape(shape)
        return np.array(value["data"], dtype=dtype).reshape(shape)
    raise StateFormatError(f"cannot decode state field {value!r:.80}")


def to_json(state: BatchState, index: int = 0) -> dict[str, Any]:
    """Student ``index`` of a batch state as a JSON-ready dict."""
    return {"format": STATE_FORMAT, "fields": {k: _encode(np.asarray(v[index])) for k, v in state.items()}}


def from_json(doc: dict[str, Any]) -> BatchState:
    """A stored single-student state as a batch of one."""
    if not isinstance(doc, dict) or doc.get("format") != STATE_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise StateFormatError(f"state format {got!r} is not {STATE_FORMAT}; rebuild it with `teachd replay`")
    return {k: _decode(v)[None, ...] for k, v in doc["fields"].items()}


def take(state: BatchState, index) -> BatchState:
    """The students at ``index`` (an int array or a boolean mask)."""
    return {k: v[index] for k, v in state.items()}


def stack(states: list[BatchState]) -> BatchState:
    """Concatenate batch states along the batch axis."""
    return {k: np.concatenate([s[k] for s in states], axis=0) for k in states[0]}
