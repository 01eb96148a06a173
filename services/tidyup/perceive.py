"""Tidy-up steps that look: SEARCH (the overview, the next object), APPROACH (drive to it,
perceive it close up, identify it), VERIFY (the posture service's verdict), and the look again
after an adjustment."""

from __future__ import annotations

import numpy as np

from services.bus.codec import NDArray
from services.perception.messages import PerceivedObject
from services.perception.pointcloud import Plane
from services.posture.geometric import identify
from services.posture.messages import PostureRequest
from services.task.errors import StepFailed
from services.tidyup import carry
from services.tidyup.context import Item, Step, Tidy, distance_xy, nearest


def search(t: Tidy, item: Item) -> np.ndarray | None:
    """Overview of the search area; the nearest object not given up is next."""
    carry.stow_for_driving(t)
    t.robot.drive(*t.site.overview_pose)
    cx, cy = t.site.search_center_xy_m
    t.robot.look_at([cx, cy, 0.0])
    reply = t.objects(item, t.config.mm_per_px)
    base = np.array(t.site.overview_pose[:2])
    candidates = [
        o
        for o in reply.objects
        if t.in_search_area(o.centroid_m)
        and all(np.linalg.norm(np.array(o.centroid_m[:2]) - f) > 0.05 for f in t.failed_at)
    ]
    t.event(
        item.index,
        Step.SEARCH,
        "info",
        f"{len(reply.objects)} objects seen, {len(candidates)} to tidy",
    )
    if not candidates:
        return None
    return np.array(nearest(candidates, base).centroid_m[:2])


def approach(t: Tidy, item: Item, target_xy: np.ndarray) -> tuple[PerceivedObject, Plane]:
    """Drive so the object is ``reach_m`` ahead, look at it, perceive it again close up."""
    x, y = target_xy
    t.robot.drive(x - t.config.reach_m, y, 0.0)
    t.robot.look_at([x, y, 0.05])
    reply = t.objects(item, t.config.mm_per_px)
    if not reply.objects:
        raise StepFailed("nothing seen at the object's place")
    obj = nearest(reply.objects, target_xy)
    if distance_xy(obj, target_xy) > 0.1:
        raise StepFailed("the object is not where the overview saw it")
    support = Plane(normal=np.array(reply.support_normal), offset_m=reply.support_offset_m)
    ident = identify(t.geometric, obj.points_world.numpy(), support, t.catalog)
    item.outcome.object_type = ident.object_type
    t.event(
        item.index,
        Step.APPROACH,
        "info",
        f"identified as {ident.object_type} ({ident.sigmas:.1f} sigma; next "
        f"{ident.runner_up} {ident.runner_up_sigmas:.1f})",
    )
    t.images(f"obj{item.index}_mask", obj.top_mask.numpy())
    t.view(f"obj{item.index}_view")
    return obj, support


def verify(t: Tidy, item: Item, obj: PerceivedObject, support: Plane) -> bool:
    """The posture service's verdict on the object as just seen: its cloud for the
    geometric verifier, and for CLIP the picture its mask was cut from (perception's
    reply carries it) with the mask."""
    seen = item.seen
    if seen is not None and seen.rgb is not None and any(o is obj for o in seen.objects):
        rgb = seen.rgb.numpy()
    else:  # (not from the last look: a picture now; the robot has not moved since)
        rgb = t.robot.snapshot()
    mask = obj.image_mask.numpy()
    frame = rgb.shape[:2] == mask.shape  # (another resolution: the cloud alone)
    reply = t.posture(
        PostureRequest(
            object_type=item.outcome.object_type,
            points_world=obj.points_world,
            support_normal=tuple(float(v) for v in support.normal),
            support_offset_m=float(support.offset_m),
            rgb=NDArray.of(rgb) if frame else None,
            mask=NDArray.of(mask.astype(bool)) if frame else None,
        )
    )
    scores = "; ".join(  # (an unavailable one without its how-to-fix)
        f"{v.verifier}: {v.detail if v.p_default is not None else v.detail.split(';')[0]}"
        for v in reply.verifiers
    )
    t.event(item.index, Step.VERIFY, "info", f"{reply.decision.value}: {reply.reason} ({scores})")
    return reply.decision.value == "default"


def look_again(
    t: Tidy, item: Item, at_xyz, reach_m: float, *, within_m: float, missing: str
) -> tuple[PerceivedObject, Plane]:
    """After an adjustment: look at ``at_xyz``, perceive within ``reach_m`` of it, and
    return the object seen nearest (within ``within_m``, else ``missing`` is the failure)
    with its support; its mask and the view go into the record."""
    x, y = float(at_xyz[0]), float(at_xyz[1])
    t.robot.look_at(at_xyz)
    reply = t.objects(item, t.config.mm_per_px, roi=(x, y, float(reach_m)))
    again = nearest(reply.objects, (x, y)) if reply.objects else None
    if again is None or distance_xy(again, (x, y)) >= within_m:
        t.view(f"obj{item.index}_view_adjusted")  # (what it saw, for the record)
        raise StepFailed(missing)
    t.images(f"obj{item.index}_mask_adjusted", again.top_mask.numpy())
    t.view(f"obj{item.index}_view_adjusted")
    support = Plane(normal=np.array(reply.support_normal), offset_m=reply.support_offset_m)
    return again, support
