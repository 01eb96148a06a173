"""The one message codec of the bus: msgspec Structs over MessagePack.

Every message type derives from :class:`Message` (tagged, so a payload names its type and
``decode_any`` can read a key it does not know). numpy arrays travel as :class:`NDArray`:
raw bytes plus dtype and shape, checked on decode; numpy scalars as Python numbers.
Decoding never trusts its input: anything malformed raises :class:`DecodeError`, which
services count and drop.
"""

from __future__ import annotations

import enum
import math
from typing import Any, TypeVar

import msgspec
import numpy as np


class DecodeError(ValueError):
    """A payload that is not a valid message of the expected type."""


_ALLOWED_DTYPES = frozenset(
    {"uint8", "uint16", "int16", "int32", "int64", "float32", "float64", "bool"}
)


class NDArray(msgspec.Struct, frozen=True):
    """A numpy array as dtype name, shape and C-order little-endian bytes."""

    dtype: str
    shape: tuple[int, ...]
    data: bytes

    def __post_init__(self) -> None:
        if self.dtype not in _ALLOWED_DTYPES:
            raise ValueError(f"dtype {self.dtype!r} not allowed")
        if any(s < 0 for s in self.shape):
            raise ValueError(f"negative dimension in shape {self.shape}")
        # math.prod: exact Python ints (np.prod wraps around on a hostile shape)
        expected = math.prod(self.shape) * np.dtype(self.dtype).itemsize
        if expected != len(self.data):
            raise ValueError(
                f"{len(self.data)} bytes do not hold a {self.dtype} array of shape {self.shape}"
            )

    @classmethod
    def of(cls, array: np.ndarray) -> NDArray:
        a = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<"))
        return cls(dtype=a.dtype.name, shape=tuple(int(s) for s in a.shape), data=a.tobytes())

    def numpy(self) -> np.ndarray:
        """A read-only view on the bytes (no copy)."""
        dtype = np.dtype(self.dtype).newbyteorder("<")
        return np.frombuffer(self.data, dtype=dtype).reshape(self.shape)


class Message(msgspec.Struct, tag=True, kw_only=True):
    """Base of every bus message. The tag is the class name."""


# --- checks a message's __post_init__ makes (a failed one is a DecodeError on the bus) -----
def check_finite(name: str, *values: float | None) -> None:
    """Every given number is finite (None: not given). A NaN or an infinity in a command
    reaches the physics engine's drives, which crash on it: it is refused at decode."""
    for v in values:
        if v is not None and not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v}")


def check_transforms(name: str, transforms: np.ndarray, tol: float = 1e-6) -> None:
    """``transforms`` [..., 4, 4] are rigid: finite, a rotation (orthonormal, det +1) and a
    last row of 0 0 0 1."""
    t = np.asarray(transforms, float).reshape(-1, 4, 4)
    if not np.isfinite(t).all():
        raise ValueError(f"{name} must be finite")
    r = t[:, :3, :3]
    eye = np.broadcast_to(np.eye(3), r.shape)
    with np.errstate(over="ignore", invalid="ignore"):  # (huge entries: not a rotation)
        rigid = (
            np.allclose(t[:, 3], [0.0, 0.0, 0.0, 1.0], atol=tol)
            and np.allclose(r @ r.transpose(0, 2, 1), eye, atol=tol)
            and np.allclose(np.linalg.det(r), 1.0, atol=tol)
        )
    if not rigid:
        raise ValueError(f"{name} must be rigid transforms (a rotation and 0 0 0 1 below)")


def _numpy_scalar(obj: Any) -> Any:
    """numpy scalars (``np.float64(0.1)`` from indexing an array) travel as Python numbers."""
    if isinstance(obj, np.generic):
        return obj.item()
    raise NotImplementedError(f"Encoding objects of type {type(obj).__name__} is unsupported")


_encoder = msgspec.msgpack.Encoder(enc_hook=_numpy_scalar)
_decoders: dict[type, msgspec.msgpack.Decoder] = {}
_registry: dict[str, type[Message]] = {}


def register(cls: type[Message]) -> type[Message]:
    """Class decorator: make a message type known to :func:`decode_any`."""
    known = _registry.get(cls.__name__)
    if known is not None and known is not cls:
        raise TypeError(f"two message types are tagged {cls.__name__!r}: {known} and {cls}")
    _registry[cls.__name__] = cls
    _decoders.pop(Any, None)  # the union changes; rebuild lazily
    return cls


M = TypeVar("M", bound=Message)


def encode(msg: Message) -> bytes:
    return _encoder.encode(msg)


def decode(data: bytes | bytearray | memoryview, type_: type[M]) -> M:
    """Decode and validate ``data`` as ``type_``; raise DecodeError on anything else."""
    dec = _decoders.get(type_)
    if dec is None:
        dec = _decoders[type_] = msgspec.msgpack.Decoder(type_)
    try:
        return dec.decode(data)
    except (msgspec.ValidationError, msgspec.DecodeError, ValueError, TypeError) as exc:
        raise DecodeError(f"invalid {type_.__name__}: {exc}") from exc


def decode_any(data: bytes | bytearray | memoryview) -> Message:
    """Decode a payload of any registered message type (used by ``stowbot bus echo``)."""
    dec = _decoders.get(Any)  # type: ignore[call-overload]
    if dec is None:
        if not _registry:
            raise DecodeError("no message types registered")
        union = _registry_union()
        dec = _decoders[Any] = msgspec.msgpack.Decoder(union)  # type: ignore[index]
    try:
        return dec.decode(data)
    except (msgspec.ValidationError, msgspec.DecodeError, ValueError, TypeError) as exc:
        raise DecodeError(f"undecodable payload: {exc}") from exc


def _registry_union() -> Any:
    types = tuple(_registry.values())
    if len(types) == 1:
        return types[0]
    from typing import Union

    return Union[types]  # noqa: UP007 - built at run time from the registry


def summarize(msg: Message, max_items: int = 6) -> dict[str, Any]:
    """A short, printable view of a message: arrays become 'float32[480, 640]'."""
    out: dict[str, Any] = {"type": type(msg).__name__}
    for field in msg.__struct_fields__:
        out[field] = _summ(getattr(msg, field), max_items)
    return out


def _summ(value: Any, max_items: int) -> Any:
    if isinstance(value, NDArray):
        a = value.numpy()
        s = f"{value.dtype}{list(value.shape)}"
        if a.size and a.dtype != np.bool_ and a.size <= 16:
            s += f" {np.array2string(a.ravel(), precision=3, separator=',')}"
        elif a.size:
            s += f" min={a.min():.3g} max={a.max():.3g}"
        return s
    if isinstance(value, Message):
        return summarize(value, max_items)
    if isinstance(value, msgspec.Struct):
        return {f: _summ(getattr(value, f), max_items) for f in value.__struct_fields__}
    if isinstance(value, (list, tuple)):
        items = [_summ(v, max_items) for v in value[:max_items]]
        if len(value) > max_items:
            items.append(f"... ({len(value)} items)")
        return items
    if isinstance(value, float):
        return round(value, 4)
    if isinstance(value, enum.Enum):
        return value.value
    return value
