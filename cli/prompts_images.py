"""``stowbot prompts capture | evaluate | tune``: the commands that work on a labelled image set.

capture renders the paper's Fig. 9 set (each tidy-up object in 2 default and 3 non-default
postures, from the head camera); evaluate scores a set with every candidate pair and the
geometric verifier; tune lets an operator try pairs and keep one. ``cli.prompts`` joins them to
the ``prompts`` group.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import cv2
import numpy as np
import typer
from rich.markup import escape
from rich.table import Table

from cli.errors import config_errors
from cli.prompts_common import (
    CategoryArg,
    ImagesOpt,
    console,
    fail,
    folder_to_edit,
    pairs_table,
    prompt_folder,
)
from services.common.yamlio import ConfigError
from services.perception.pointcloud import Plane
from services.posture.clip_verifier import ClipVerifier
from services.posture.dataset import (
    ImageLabel,
    ImageSet,
    LabelledImage,
    load_image_set,
    shown_posture,
    shows_default,
    write_image,
    write_labels,
)
from services.posture.evaluation import Evaluation, ImageResult, Verifiers, contact_sheet, evaluate
from services.posture.fusion import Decision
from services.posture.prompts import (
    Category,
    CategoryMap,
    CategoryPrompts,
    PromptEditError,
    PromptPair,
    category_of,
    load_all,
    load_category,
    load_category_map,
    prompts_dir,
    save_category,
    with_pair_added,
    with_selected,
)
from services.posture.verdict import VerifierResult
from services.world.spec import (
    Catalog,
    ObjectPlacement,
    Pose2D,
    Posture,
    load_catalog,
    load_scene,
)

if TYPE_CHECKING:  # sapien loads slowly: the sim is imported when capture needs it
    from services.camera.driver import RGBD
    from services.perception.objects import DetectedObject

app = typer.Typer()


# --- capture: the Fig. 9 image set (sim side) --------------------------------------------------
# Per category: (posture, yaw) x 5 — two default, three non-default. An upside-down can or box
# looks like its default posture, so their third non-default posture is a lying one at another
# yaw; the bottle's upside-down posture is tried as commanded (and may topple: the label says
# what it came to rest in).
FIG9_PLAN: dict[Category, tuple[tuple[Posture, float], ...]] = {
    Category.CAN: (
        (Posture.DEFAULT, 0.0),
        (Posture.DEFAULT_ROTATED, 90.0),
        (Posture.LYING, 0.0),
        (Posture.LYING_OTHER, 0.0),
        (Posture.LYING, 45.0),
    ),
    Category.BOTTLE: (
        (Posture.DEFAULT, 30.0),
        (Posture.DEFAULT_ROTATED, 120.0),
        (Posture.LYING, 0.0),
        (Posture.LYING_OTHER, 30.0),
        (Posture.UPSIDE_DOWN, 0.0),
    ),
    Category.BOX: (
        (Posture.DEFAULT, 20.0),
        (Posture.DEFAULT_ROTATED, 110.0),
        (Posture.LYING, 0.0),
        (Posture.LYING_OTHER, 0.0),
        (Posture.LYING_OTHER, 60.0),
    ),
    Category.OTHERS: (
        (Posture.DEFAULT, 0.0),
        (Posture.DEFAULT_ROTATED, 90.0),
        (Posture.LYING, 0.0),
        (Posture.LYING_OTHER, 0.0),
        (Posture.UPSIDE_DOWN, 0.0),
    ),
}
# Where in the search area each of an object's five images puts it (from the centre, metres),
# so the two default postures of a round can are not the same picture.
FIG9_SPOTS_M = ((0.0, 0.0), (0.10, 0.15), (-0.08, -0.12), (0.06, -0.16), (-0.10, 0.12))
CAPTURE_STANDOFF_M = 0.9  # base to object: the robot's own body stays out of view
CAPTURE_SETTLE_S = 1.5  # long enough for a toppling bottle to come to rest


def object_at_centre(frame: RGBD) -> tuple[np.ndarray, np.ndarray, Plane]:
    """Perception on the frame: the detected object nearest the image centre (the head aims
    at it) — its mask, its points and the support plane."""
    from services.perception.objects import detect_objects

    found = detect_objects(frame)
    if not found.objects:
        raise RuntimeError("perception found no object in the frame (see --standoff-m, --width)")
    h, w = frame.depth_m.shape

    def off_centre(obj: DetectedObject) -> float:
        rows, cols = np.nonzero(obj.image_mask)
        return float(np.hypot(rows.mean() - h / 2, cols.mean() - w / 2))

    obj = min(found.objects, key=off_centre)
    return obj.image_mask, obj.points_world, found.support


def capture_fig9(
    scene_name: str, out: Path, *, seed: int | None, width: int | None, standoff_m: float
) -> ImageSet:
    """Render and write the labelled set: every object of the scene in its category's plan."""
    from services.common.geometry import quat_wxyz_to_matrix
    from services.sim.staging import render_object

    spec = load_scene(scene_name)
    catalog = load_catalog()
    category_map = load_category_map(prompts_dir(), catalog)
    seed = spec.seed if seed is None else seed
    area = spec.search_area
    if area is None:
        raise ConfigError(scene_name, None, "search_area", "the scene needs a search area")
    labels: list[ImageLabel] = []
    camera = None
    with console.status("rendering") as status:
        for obj_type in dict.fromkeys(o.type for o in spec.objects):
            model = catalog.objects[obj_type]
            category = category_of(obj_type, category_map, catalog)
            for k, ((posture, yaw), (dx, dy)) in enumerate(
                zip(FIG9_PLAN[category], FIG9_SPOTS_M, strict=True), start=1
            ):
                name = f"{obj_type}_{k}_{posture.value}"
                status.update(f"rendering {name}")
                placement = ObjectPlacement(
                    type=obj_type,
                    name=obj_type,
                    posture=posture,
                    pose=Pose2D(x_m=area.center_m[0] + dx, y_m=area.center_m[1] + dy, yaw_deg=yaw),
                )
                world, frame = render_object(
                    spec, placement, seed, width, standoff_m, CAPTURE_SETTLE_S
                )
                try:
                    mask, points, support = object_at_centre(frame)
                except RuntimeError as exc:
                    raise RuntimeError(f"{name}: {exc}") from None
                entity = world.objects[obj_type][1]  # labelling only: which posture it shows
                shown = shown_posture(quat_wxyz_to_matrix(entity.pose.q), posture)
                label = ImageLabel(
                    name=name,
                    object_type=obj_type,
                    category=category,
                    commanded_posture=posture.value,
                    yaw_deg=yaw,
                    shown_posture=shown,
                    is_default=shows_default(shown, model.upside_down_is_default),
                )
                write_image(out, label, frame.rgb, mask, points, support)
                labels.append(label)
                camera = frame.rgb.shape
    assert camera is not None
    image_set = ImageSet(
        scene=spec.name, seed=seed, camera="head", width=camera[1], height=camera[0], images=labels
    )
    write_labels(out, image_set)
    return image_set


@app.command()
def capture(
    scene: Annotated[
        str, typer.Option(help="Scene whose objects and camera to use.")
    ] = "home_tidyup",
    out: Annotated[Path, typer.Option(help="Folder for the images and labels.json.")] = Path(
        "posture_images"
    ),
    seed: Annotated[int | None, typer.Option(help="Seed (default: the scene's).")] = None,
    width: Annotated[int | None, typer.Option(help="Head camera width (keeps aspect).")] = None,
    standoff_m: Annotated[
        float, typer.Option(help="Base-to-object distance.", min=0.5)
    ] = CAPTURE_STANDOFF_M,
) -> None:
    """Render the Fig. 9 set: each object in 2 default + 3 non-default postures (25 images)."""
    with config_errors():
        try:
            image_set = capture_fig9(scene, out, seed=seed, width=width, standoff_m=standoff_m)
        except RuntimeError as exc:  # perception saw nothing where the object was put
            raise fail(str(exc), code=1) from None
    table = Table(
        "image", "object", "commanded", "came to rest", "default?", title=f"captured {out}"
    )
    for label in image_set.images:
        table.add_row(
            label.name,
            label.object_type,
            label.commanded_posture,
            label.shown_posture,
            "yes" if label.is_default else "no",
        )
    console.print(table)
    console.print(f"wrote {len(image_set.images)} images and {out / 'labels.json'}")


# --- evaluate / tune ---------------------------------------------------------------------------
def load_evaluation_inputs(
    directory: Path, images_dir: Path
) -> tuple[dict[Category, CategoryPrompts], Catalog, list[LabelledImage], CategoryMap]:
    catalog = load_catalog()
    prompts = load_all(directory)
    category_map = load_category_map(directory, catalog)
    _, images = load_image_set(images_dir)
    return prompts, catalog, images, category_map


def _tick(ok: bool) -> str:
    return "[green]✓[/]" if ok else "[red]✗[/]"


def _verdict_cell(result: VerifierResult, truth: bool) -> str:
    if not result.available:
        return "[dim]n/a[/]"
    return f"{result.p_default:.2f} {_tick(result.is_default == truth)}"


def _fused_cell(r: ImageResult) -> str:
    if r.fused.decision is Decision.ABSTAIN:
        return "[yellow]abstain[/]"
    return f"{r.fused.decision.value} {_tick((r.fused.decision is Decision.DEFAULT) == r.truth)}"


def image_table(evaluation: Evaluation, category: Category) -> Table:
    rows = evaluation.for_category(category)
    prompts = evaluation.prompts[category]
    table = Table(
        title=f"{category.value}: P(default) per image (selected pair {prompts.selected})",
        title_justify="left",
        caption="geometric: cloud vs resting postures; pair N: CLIP softmax over pair N; "
        "fused: geometric + CLIP's selected pair",
        caption_justify="left",
    )
    for column in ("image", "rests", "truth", "geometric"):
        table.add_column(column)
    if evaluation.clip_available:
        for k in range(1, len(prompts.pairs) + 1):
            table.add_column(f"pair {k}" + ("*" if k == prompts.selected else ""), justify="right")
    table.add_column("fused")
    for r in rows:
        cells = [
            r.image.label.name,
            r.image.label.shown_posture,
            "default" if r.truth else "non-default",
            _verdict_cell(r.geometric, r.truth),
        ]
        if r.pair_scores is not None:
            cells += [f"{p:.2f} {_tick((p >= 0.5) == r.truth)}" for p in r.pair_scores[:, 0]]
        table.add_row(*cells, _fused_cell(r))
    return table


def accuracy_table(evaluation: Evaluation, category: Category) -> Table:
    rows = evaluation.for_category(category)
    prompts = evaluation.prompts[category]
    n = len(rows)
    table = Table(title=f"{category.value}: accuracy over {n} images", title_justify="left")
    for column in ("verifier", "default prompt", "non-default prompt", "correct"):
        table.add_column(column)
    geo = sum(r.geometric.available and r.geometric.is_default == r.truth for r in rows)
    table.add_row("geometric", "", "", f"{geo}/{n}")
    accuracy = evaluation.pair_accuracy(category)
    if accuracy is None:
        table.add_row("clip", "[dim]unavailable[/]", "", "[dim]n/a[/]")
    else:
        for k, (pair, (ok, total)) in enumerate(zip(prompts.pairs, accuracy, strict=True), start=1):
            mark = " (selected)" if k == prompts.selected else ""
            table.add_row(f"clip pair {k}{mark}", pair.default, pair.non_default, f"{ok}/{total}")
    decided = [r for r in rows if r.fused.decision is not Decision.ABSTAIN]
    fused_ok = sum((r.fused.decision is Decision.DEFAULT) == r.truth for r in decided)
    table.add_row("fused", "", "", f"{fused_ok}/{n} ({n - len(decided)} abstained)")
    return table


def _evaluate(
    ctx: typer.Context,
    images_dir: Path,
    categories: Sequence[Category],
    clip: ClipVerifier,
    candidates: CategoryPrompts | None = None,
) -> Evaluation:
    """Score the images of ``categories``; ``candidates`` replaces its category's file."""
    with config_errors():
        prompts, catalog, images, category_map = load_evaluation_inputs(
            prompt_folder(ctx), images_dir
        )
    if candidates is not None:
        prompts = {**prompts, candidates.category: candidates}
    chosen = [
        i for i in images if category_of(i.label.object_type, category_map, catalog) in categories
    ]
    if not chosen:
        names = ", ".join(c.value for c in categories)
        raise fail(f"no image in {images_dir} shows an object of category {names}")
    with console.status(f"scoring {len(chosen)} images"):
        return evaluate(
            chosen,
            prompts=prompts,
            category_map=category_map,
            catalog=catalog,
            verifiers=Verifiers(clip=clip),
        )


def print_evaluation(evaluation: Evaluation, categories: Sequence[Category]) -> None:
    console.print(f"CLIP: {evaluation.clip_status}", highlight=False, soft_wrap=True)
    for category in categories:
        if evaluation.for_category(category):
            console.print(image_table(evaluation, category))
            console.print(accuracy_table(evaluation, category))


def write_sheet(evaluation: Evaluation, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(contact_sheet(evaluation.results), cv2.COLOR_RGB2BGR))
    console.print(f"contact sheet: {path}")


@app.command("evaluate")
def evaluate_cmd(
    ctx: typer.Context,
    images: ImagesOpt,
    category: Annotated[Category | None, typer.Argument(help="Category to evaluate.")] = None,
    all_: Annotated[bool, typer.Option("--all", help="Evaluate every category.")] = False,
    sheet: Annotated[
        Path | None, typer.Option(help="Contact sheet PNG (default: in --images).")
    ] = None,
) -> None:
    """Score each image with every candidate pair (and the geometric verifier)."""
    if (category is None) == (not all_):
        raise fail("give a CATEGORY or --all (not both)")
    categories = list(Category) if all_ else [category]
    evaluation = _evaluate(ctx, images, categories, ClipVerifier())
    print_evaluation(evaluation, categories)
    name = "contact_sheet.png" if all_ else f"contact_sheet_{category.value}.png"
    write_sheet(evaluation, sheet or images / name)


TUNE_CHOICES = "a pair number to select it and save, 'n' to type a new pair, 'q' to quit"


@app.command()
def tune(ctx: typer.Context, category: CategoryArg, images: ImagesOpt) -> None:
    """Interactive: show the evaluation, type new pairs or pick one, save the chosen pair."""
    directory = prompt_folder(ctx)
    clip = ClipVerifier()
    if not clip.available:
        raise fail(f"CLIP {clip.status()}; tuning prompts needs CLIP weights", code=1)
    with config_errors():
        candidates = load_category(category, directory)
    while True:
        evaluation = _evaluate(ctx, images, [category], clip, candidates)
        print_evaluation(evaluation, [category])
        console.print(pairs_table(candidates, f"{category.value} candidate pairs"))
        choice = typer.prompt(f"Choose: {TUNE_CHOICES}").strip().lower()
        if choice == "q":
            console.print("quit: nothing saved")
            return
        try:
            if choice == "n":
                pair = PromptPair(
                    default=typer.prompt("Prompt for the default posture").strip(),
                    non_default=typer.prompt("Prompt for the non-default postures").strip(),
                    note="typed in `prompts tune`",
                )
                candidates = with_pair_added(candidates, pair, select=False)
                continue
            if not choice.isdigit():
                console.print(f"[yellow]not understood:[/] {choice!r}; type {TUNE_CHOICES}")
                continue
            candidates = with_selected(candidates, int(choice))
        except (PromptEditError, ValueError) as exc:
            console.print(f"[bold red]rejected:[/] {escape(str(exc))}")
            continue
        with config_errors():
            path = save_category(candidates, folder_to_edit(ctx))
        console.print(
            f"selected pair {candidates.selected}; wrote {path} (previous: {path.name}.bak)"
        )
        return
