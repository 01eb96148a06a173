"""The message codec: round trips, and that decoding never trusts its input."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from services.arm.messages import ArmReply, EffectorAction, EffectorCommand, EffectorState
from services.bus import codec
from services.bus.codec import DecodeError, NDArray
from services.bus.messages import (
    Ack,
    BaseGoal,
    CaptureRequest,
    Clock,
    ErrorReply,
    Header,
    Health,
    HealthRequest,
    JointState,
    JointTargets,
    LidarScan,
    RGBDFrame,
    SimCommand,
    SimOp,
    SimStatus,
)
from services.robots.description import EffectorKind


def rgbd(h: int = 4, w: int = 6) -> RGBDFrame:
    return RGBDFrame(
        header=Header(stamp_s=2.0, seq=7, frame_id="head_camera"),
        camera="head",
        rgb=NDArray.of(np.arange(h * w * 3, dtype=np.uint8).reshape(h, w, 3)),
        depth_m=NDArray.of(np.full((h, w), 1.25, np.float32)),
        intrinsics=NDArray.of(np.array([[500.0, 0, 3], [0, 500, 2], [0, 0, 1]])),
        camera_to_world=NDArray.of(np.eye(4)),
        near_m=0.1,
        far_m=8.0,
    )


def lidar() -> LidarScan:
    return LidarScan(
        header=Header(stamp_s=1.0),
        lidar="base",
        angle_min_rad=-1.5,
        angle_increment_rad=0.01,
        range_min_m=0.05,
        range_max_m=10.0,
        ranges_m=NDArray.of(np.array([1.0, np.inf, 2.5], np.float32)),
        lidar_to_world=NDArray.of(np.eye(4)),
    )


MESSAGES = [
    Clock(sim_time_s=1.5, step=750, dt_s=0.002, paused=False, realtime_factor=0.98),
    SimCommand(op=SimOp.STEP, steps=10),
    SimCommand(op=SimOp.RESET, seed=3),
    SimStatus(
        scene="home_tidyup",
        seed=1,
        sim_time_s=0,
        step=0,
        paused=True,
        physics_hz=500,
        cameras=["head"],
        lidars=["base"],
        robot="fetch",
    ),
    JointState(
        header=Header(stamp_s=0.5), names=["a", "b"], positions=[0.1, 0.2], velocities=[0.0, 0.0]
    ),
    JointTargets(names=["a"], positions=[1.0], duration_s=3.0),
    BaseGoal(x_m=1.0, y_m=-0.5, yaw_rad=0.3),
    rgbd(),
    CaptureRequest(),
    lidar(),
    Health(
        service="sim",
        robot="robot0",
        pid=1,
        uptime_s=2.0,
        msgs_in=1,
        msgs_out=2,
        decode_errors=0,
        info={"scene": "store", "rtf": 0.9, "ok": True, "n": 3},
    ),
    HealthRequest(),
    Ack(detail="done"),
    ErrorReply(code="bad_request", message="nope"),
    EffectorCommand(effector="gripper", action=EffectorAction.GRIP, opening_m=0.0),
    EffectorCommand(effector="cup", action=EffectorAction.RELEASE, duration_s=0.3),
    ArmReply(ok=True),
    ArmReply(
        ok=True,
        effector=EffectorState(
            name="gripper", kind=EffectorKind.PARALLEL_GRIPPER, holding=True, opening_m=0.066
        ),
    ),
    ArmReply(
        ok=False,
        reason="lost the seal",
        effector=EffectorState(name="cup", kind=EffectorKind.SUCTION_CUP, vacuum_kpa=12.5),
    ),
]


def _id(msg: codec.Message) -> str:
    return type(msg).__name__


@pytest.mark.parametrize("msg", MESSAGES, ids=[f"{_id(m)}-{i}" for i, m in enumerate(MESSAGES)])
def test_round_trip(msg: codec.Message) -> None:
    data = codec.encode(msg)
    assert codec.decode(data, type(msg)) == msg
    assert codec.decode_any(data) == msg


def test_arrays_come_back_equal_and_read_only() -> None:
    frame = codec.decode(codec.encode(rgbd()), RGBDFrame)
    np.testing.assert_array_equal(frame.rgb.numpy(), rgbd().rgb.numpy())
    assert frame.depth_m.numpy().dtype == np.float32
    assert not frame.rgb.numpy().flags.writeable


def test_big_endian_array_is_stored_little_endian() -> None:
    a = NDArray.of(np.array([1.0, 2.0], dtype=">f4"))
    assert a.data == np.array([1.0, 2.0], dtype="<f4").tobytes()
    np.testing.assert_array_equal(a.numpy(), [1.0, 2.0])


def _tamper(msg: codec.Message, field: str, **change: object) -> bytes:
    plain = msgspec.msgpack.decode(codec.encode(msg))
    plain[field] = {**plain[field], **change}
    return msgspec.msgpack.encode(plain)


@pytest.mark.parametrize(
    "data, problem",
    [
        (_tamper(rgbd(), "depth_m", data=b"\0" * 10), "bytes do not hold"),
        (_tamper(rgbd(), "depth_m", dtype="float16"), "not allowed"),
        (_tamper(rgbd(), "depth_m", dtype="object"), "not allowed"),
        (_tamper(rgbd(), "depth_m", shape=[-4, -6]), "negative"),
        (_tamper(rgbd(), "depth_m", shape=[2**32, 2**32], data=b""), "bytes do not hold"),
        (_tamper(rgbd(), "rgb", shape=[72], data=b"\0" * 72), "rgb must be"),
        (_tamper(rgbd(), "depth_m", dtype="float64", data=b"\0" * 192), "depth_m must be"),
    ],
    ids=[
        "short-data",
        "float16",
        "object",
        "negative-shape",
        "overflowing-shape",
        "flat-rgb",
        "float64-depth",
    ],
)
def test_malformed_frame_is_rejected(data: bytes, problem: str) -> None:
    with pytest.raises(DecodeError, match=problem):
        codec.decode(data, RGBDFrame)


@pytest.mark.parametrize(
    "kwargs, problem",
    [
        ({"dtype": "float32", "shape": (2,), "data": b"\0" * 4}, "bytes do not hold"),
        ({"dtype": "complex64", "shape": (1,), "data": b"\0" * 8}, "not allowed"),
    ],
    ids=["wrong-length", "bad-dtype"],
)
def test_ndarray_checks_at_construction(kwargs: dict, problem: str) -> None:
    with pytest.raises(ValueError, match=problem):
        NDArray(**kwargs)


@pytest.mark.parametrize(
    "kwargs, problem",
    [
        ({"action": EffectorAction.GRIP, "opening_m": -0.01}, "opening_m must be in"),
        ({"action": EffectorAction.RELEASE, "opening_m": 0.5}, "opening_m must be in"),
        ({"action": EffectorAction.RELEASE, "opening_m": 0.0}, "a release opens"),
        ({"action": "squeeze"}, "action must be one of"),
        ({"action": None}, "action must be one of"),
        ({"action": EffectorAction.GRIP, "duration_s": 0.0}, "duration_s must be in"),
        ({"action": EffectorAction.GRIP, "effector": ""}, "effector must be a name"),
    ],
    ids=[
        "negative",
        "too-wide",
        "release-to-closed",
        "unknown-action",
        "no-action",
        "instant",
        "no-name",
    ],
)
def test_effector_command_checks_at_construction(kwargs: dict, problem: str) -> None:
    with pytest.raises(ValueError, match=problem):
        EffectorCommand(**{"effector": "gripper", **kwargs})


def test_effector_command_takes_an_action_by_its_value() -> None:
    cmd = EffectorCommand(effector="gripper", action="release", opening_m=0.1)
    assert cmd.action is EffectorAction.RELEASE
    payload = {"type": "EffectorCommand", "effector": "gripper", "action": "squeeze"}
    with pytest.raises(DecodeError):
        codec.decode(msgspec.msgpack.encode(payload), EffectorCommand)


@pytest.mark.parametrize(
    "data, type_",
    [
        (b"", Ack),
        (b"\xc1\xc1", Ack),
        (codec.encode(Ack()), Health),
        (
            msgspec.msgpack.encode({"type": "JointTargets", "names": ["a"], "positions": []}),
            JointTargets,
        ),
        (msgspec.msgpack.encode({"type": "SimCommand", "op": "explode"}), SimCommand),
        (
            msgspec.msgpack.encode({"type": "BaseGoal", "x_m": "far", "y_m": 0, "yaw_rad": 0}),
            BaseGoal,
        ),
    ],
    ids=["empty", "garbage", "other-type", "failed-check", "bad-enum", "wrong-field-type"],
)
def test_decode_raises_decode_error(data: bytes, type_: type[codec.Message]) -> None:
    with pytest.raises(DecodeError):
        codec.decode(data, type_)


def test_decode_any_rejects_an_unknown_tag() -> None:
    with pytest.raises(DecodeError):
        codec.decode_any(msgspec.msgpack.encode({"type": "NoSuchMessage"}))


def test_register_refuses_a_second_type_with_the_same_tag() -> None:
    class Ack(codec.Message):  # the clash is the point
        pass

    with pytest.raises(TypeError, match="tagged 'Ack'"):
        codec.register(Ack)


def test_summarize_shows_arrays_as_dtype_and_shape() -> None:
    summary = codec.summarize(rgbd())
    assert summary["type"] == "RGBDFrame"
    assert summary["rgb"].startswith("uint8[4, 6, 3] min=0 max=71")
    assert summary["intrinsics"].startswith("float64[3, 3] [")
    assert summary["header"] == {"stamp_s": 2.0, "seq": 7, "frame_id": "head_camera"}


def test_summarize_shows_enum_values() -> None:
    assert codec.summarize(SimCommand(op=SimOp.PAUSE))["op"] == "pause"


def test_numpy_scalars_travel_as_python_numbers() -> None:
    """A float read out of an array (np.float64) in a request field: the CI failure of stop 7,
    a re-place's region of interest built from a grasp position."""
    from services.perception.messages import ObjectsRequest

    msg = ObjectsRequest(mm_per_px=np.float32(2.0), roi=(np.float64(0.25), np.float64(-1.5), 0.08))
    back = codec.decode(codec.encode(msg), ObjectsRequest)
    assert back.roi == (0.25, -1.5, 0.08) and back.mm_per_px == 2.0
    assert type(back.roi[0]) is float


def test_other_unknown_types_are_still_refused() -> None:
    from services.perception.messages import ObjectsRequest

    with pytest.raises(NotImplementedError, match="complex"):
        codec.encode(ObjectsRequest(mm_per_px=complex(1, 1)))  # type: ignore[arg-type]


# --- commands with numbers that must be finite ----------------------------------------------
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from services.arm.messages import MAX_PATH_POSES, PathGoal, PoseGoal  # noqa: E402

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [float("nan"), float("inf"), -float("inf"), 1e308, -0.0]
)


def _raw(tag: str, **fields) -> bytes:
    """A payload as another process could send it: no checks on this side."""
    return msgspec.msgpack.encode({"type": tag, **fields})


def _numbers(msg) -> list[float]:
    out = []
    for name in msg.__struct_fields__:
        v = getattr(msg, name)
        if isinstance(v, NDArray):
            out += np.asarray(v.numpy(), float).ravel().tolist()
        elif isinstance(v, float):
            out.append(v)
        elif isinstance(v, list):
            out += [x for x in np.ravel(np.asarray(v, dtype=object)) if isinstance(x, float)]
    return out


def _pose(values: list[float]) -> bytes:
    t = np.eye(4)
    t[:3, 3] = values[:3]
    t[0, 0] = values[3]
    return NDArray.of(t).data


@settings(max_examples=300, deadline=None)
@given(
    kind=st.sampled_from(["JointTargets", "BaseGoal", "PoseGoal", "PathGoal"]),
    values=st.lists(ANY_FLOAT, min_size=4, max_size=4),
)
def test_a_command_with_any_numbers_decodes_finite_or_not_at_all(kind, values) -> None:
    a, b, c, d = values
    payloads = {
        "JointTargets": _raw(
            "JointTargets", names=["x", "y"], positions=[a, b], duration_s=c, via=[[d, 0.0]]
        ),
        "BaseGoal": _raw("BaseGoal", x_m=a, y_m=b, yaw_rad=c, max_speed_m_s=d),
        "PoseGoal": _raw(
            "PoseGoal",
            tcp_to_world={"dtype": "float64", "shape": [4, 4], "data": _pose(values)},
            duration_s=1.0,
            torso_m=d,
        ),
        "PathGoal": _raw(
            "PathGoal",
            tcp_to_world={"dtype": "float64", "shape": [1, 4, 4], "data": _pose(values)},
            duration_s=abs(c) if 0 < abs(c) <= 60 else 1.0,
        ),
    }
    types = {"JointTargets": JointTargets, "BaseGoal": BaseGoal, "PoseGoal": PoseGoal}
    try:
        msg = codec.decode(payloads[kind], types.get(kind, PathGoal))
    except DecodeError:
        return
    assert all(np.isfinite(_numbers(msg))), msg


@pytest.mark.parametrize(
    ("payload", "type_", "problem"),
    [
        (_raw("BaseGoal", x_m=float("nan"), y_m=0.0, yaw_rad=0.0), BaseGoal, "finite"),
        (_raw("BaseGoal", x_m=0.0, y_m=0.0, yaw_rad=float("inf")), BaseGoal, "finite"),
        (
            _raw("JointTargets", names=["wrist_flex_joint"], positions=[float("nan")]),
            JointTargets,
            "positions must be finite",
        ),
        (
            _raw("JointTargets", names=["a"], positions=[0.0], duration_s=float("nan")),
            JointTargets,
            "duration_s must be finite",
        ),
        (
            _raw("JointTargets", names=["a"], positions=[0.0], via=[[float("inf")]]),
            JointTargets,
            "via must be finite",
        ),
        (
            _raw(
                "PoseGoal",
                tcp_to_world={
                    "dtype": "float64",
                    "shape": [4, 4],
                    "data": NDArray.of(2 * np.eye(4)).data,
                },
            ),
            PoseGoal,
            "rigid",
        ),
        (
            _raw(
                "PathGoal",
                tcp_to_world={
                    "dtype": "float64",
                    "shape": [MAX_PATH_POSES + 1, 4, 4],
                    "data": np.repeat(np.eye(4)[None], MAX_PATH_POSES + 1, axis=0).tobytes(),
                },
            ),
            PathGoal,
            "at most",
        ),
    ],
    ids=[
        "base-nan-x",
        "base-inf-yaw",
        "joint-nan",
        "duration-nan",
        "via-inf",
        "pose-scaled",
        "path-long",
    ],
)
def test_a_bad_command_is_refused_at_decode_with_the_reason(payload, type_, problem) -> None:
    with pytest.raises(DecodeError, match=problem):
        codec.decode(payload, type_)
