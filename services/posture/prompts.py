"""CLIP prompt pairs per object category (``prompts/<category>.yaml``) and the type -> category map.

The tidy-up paper (III.C, Table I) gives one contrastive pair per category — can, bottle, box,
others — picked by a human. Each category file holds several candidate pairs and the number of
the selected one (1-based, as ``stowbot prompts show`` numbers them). ``categories.yaml`` maps
object types to the category whose prompts describe them; a type it does not list uses its
catalog category.

Files are validated on load (errors name file, line and field) and on save; a save writes a
temporary file and renames it over the old one, after copying the old one to ``<name>.bak``.
The folder is ``$STOWBOT_PROMPTS`` when set, else the repository's ``prompts/``.
"""

from __future__ import annotations

import enum
from pathlib import Path

import msgspec
import yaml

from services.common.operator_files import for_editing, in_use
from services.common.yamlio import (
    ConfigError,
    FieldProblem,
    atomic_write_text,
    load_typed,
)
from services.world.spec import Catalog


class Category(enum.Enum):
    """The prompt categories (the tidy-up paper's Table I): what CLIP is asked about an object.
    Which object type is which is this package's mapping (``prompts/categories.yaml``), not
    the catalog's: an object it does not list is ``others``."""

    CAN = "can"
    BOTTLE = "bottle"
    BOX = "box"
    OTHERS = "others"


PROMPTS_ENV = "STOWBOT_PROMPTS"
DEFAULT_PROMPTS_DIR = Path(__file__).resolve().parents[2] / "prompts"
CATEGORY_MAP_FILE = "categories.yaml"
# CLIP's text encoder reads 77 tokens; a prompt this long is already a sentence too many.
MAX_PROMPT_CHARS = 200


def _prompt_text(name: str, text: str) -> None:
    if not text.strip():
        raise ValueError(f"{name} must not be empty")
    if text != text.strip() or "\n" in text:
        raise ValueError(f"{name} must be one line without surrounding spaces: {text!r}")
    if len(text) > MAX_PROMPT_CHARS:
        raise ValueError(f"{name} is {len(text)} characters; keep it under {MAX_PROMPT_CHARS}")


class PromptPair(msgspec.Struct, kw_only=True, forbid_unknown_fields=True, frozen=True):
    """A contrastive pair: the text for the default posture and for the non-default ones."""

    default: str
    non_default: str
    note: str = ""  # where the pair comes from (e.g. "tidy-up paper, Table I")

    def __post_init__(self) -> None:
        _prompt_text("default", self.default)
        _prompt_text("non_default", self.non_default)
        if self.default.casefold() == self.non_default.casefold():
            raise ValueError("default and non_default prompts must differ")


class CategoryPrompts(msgspec.Struct, kw_only=True, forbid_unknown_fields=True, frozen=True):
    category: Category
    selected: int  # 1-based number of the pair in use
    pairs: list[PromptPair]

    def __post_init__(self) -> None:
        # FieldProblem (a ValueError) names the field; load_typed turns it into file:line.
        if not self.pairs:
            raise FieldProblem(("pairs",), "a category needs at least one prompt pair")
        if not (1 <= self.selected <= len(self.pairs)):
            raise FieldProblem(
                ("selected",),
                f"selected must be a pair number from 1 to {len(self.pairs)}, got {self.selected}",
            )
        seen: dict[tuple[str, str], int] = {}
        for i, p in enumerate(self.pairs, start=1):
            key = (p.default.casefold(), p.non_default.casefold())
            if key in seen:
                raise FieldProblem(("pairs", i - 1), f"pair {i} repeats pair {seen[key]}")
            seen[key] = i

    @property
    def selected_pair(self) -> PromptPair:
        return self.pairs[self.selected - 1]


class CategoryMap(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    types: dict[str, Category]


class PromptEditError(ValueError):
    """An edit that would make a prompt file invalid (nothing is written)."""


# --- where the files are ------------------------------------------------------------------
def prompts_dir(override: Path | None = None) -> Path:
    """``override``, else ``$STOWBOT_PROMPTS``, else the current folder's ``prompts/``, else
    the shipped one (:mod:`services.common.operator_files`)."""
    if override is not None:
        return override
    return in_use(PROMPTS_ENV, "prompts", DEFAULT_PROMPTS_DIR)


def prompts_to_edit(directory: Path) -> tuple[Path, bool]:
    """Where an edit of the prompt folder ``directory`` is written (the current folder's
    copy of the shipped one, made first when needed: True)."""
    return for_editing(directory, "prompts", DEFAULT_PROMPTS_DIR)


def category_path(category: Category, directory: Path) -> Path:
    return directory / f"{category.value}.yaml"


# --- load -----------------------------------------------------------------------------------
def load_category(category: Category, directory: Path) -> CategoryPrompts:
    """Read and validate ``<category>.yaml``; ConfigError names file, line and field."""

    def check(prompts: CategoryPrompts) -> None:
        if prompts.category is not category:
            raise FieldProblem(
                ("category",),
                f"file {category.value}.yaml must hold category {category.value!r}, "
                f"not {prompts.category.value!r}",
            )

    return load_typed(category_path(category, directory), CategoryPrompts, check)


def load_all(directory: Path) -> dict[Category, CategoryPrompts]:
    """Every category's prompts; a missing category file is an error."""
    return {c: load_category(c, directory) for c in Category}


def load_category_map(directory: Path, catalog: Catalog) -> CategoryMap:
    def check(m: CategoryMap) -> None:
        for name in m.types:
            if name not in catalog.objects:
                raise FieldProblem(
                    ("types", name),
                    f"unknown object type {name!r}; known: {', '.join(sorted(catalog.objects))}",
                )

    return load_typed(directory / CATEGORY_MAP_FILE, CategoryMap, check)


def category_of(object_type: str, category_map: CategoryMap, catalog: Catalog) -> Category:
    """The prompt category of an object type: the map's entry, else ``others`` (Table I's
    group for everything else)."""
    if object_type not in catalog.objects:
        raise KeyError(f"unknown object type {object_type!r}")
    return category_map.types.get(object_type, Category.OTHERS)


# --- edit (pure: each returns a new, validated value) ---------------------------------------
def _rebuilt(prompts: CategoryPrompts, **changes: object) -> CategoryPrompts:
    try:
        return msgspec.structs.replace(prompts, **changes)
    except ValueError as exc:
        raise PromptEditError(str(exc)) from None


def with_pair_added(prompts: CategoryPrompts, pair: PromptPair, select: bool) -> CategoryPrompts:
    pairs = [*prompts.pairs, pair]
    return _rebuilt(prompts, pairs=pairs, selected=len(pairs) if select else prompts.selected)


def with_pair_removed(prompts: CategoryPrompts, number: int) -> CategoryPrompts:
    _check_number(prompts, number)
    if number == prompts.selected:
        raise PromptEditError(f"pair {number} is the selected pair; select another one first")
    pairs = [p for i, p in enumerate(prompts.pairs, start=1) if i != number]
    selected = prompts.selected - 1 if number < prompts.selected else prompts.selected
    return _rebuilt(prompts, pairs=pairs, selected=selected)


def with_selected(prompts: CategoryPrompts, number: int) -> CategoryPrompts:
    _check_number(prompts, number)
    return _rebuilt(prompts, selected=number)


def _check_number(prompts: CategoryPrompts, number: int) -> None:
    if not (1 <= number <= len(prompts.pairs)):
        raise PromptEditError(
            f"{prompts.category.value} has pairs 1 to {len(prompts.pairs)}; "
            f"there is no pair {number}"
        )


# --- save -----------------------------------------------------------------------------------
_HEADER = """\
# CLIP prompt pairs for the {category!r} category (tidy-up paper, III.C and Table I).
# `selected` is the number (from 1) of the pair the posture verifier uses. Edit with
# `stowbot prompts add|remove|select|tune`: every write is validated, atomic, and keeps the
# previous file as {category}.yaml.bak.
"""


def to_yaml(prompts: CategoryPrompts) -> str:
    data = msgspec.to_builtins(prompts)
    body = yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=1000)
    return _HEADER.format(category=prompts.category.value) + body


def save_category(prompts: CategoryPrompts, directory: Path) -> Path:
    """Validate ``prompts`` by reading back what will be written, then write it atomically."""
    path = category_path(prompts.category, directory)
    text = to_yaml(prompts)
    try:
        again = msgspec.convert(yaml.safe_load(text), CategoryPrompts)
    except msgspec.ValidationError as exc:
        raise ConfigError(path, None, None, f"refusing to write an invalid file: {exc}") from exc
    if again != prompts:
        raise ConfigError(path, None, None, "refusing to write: the YAML does not read back equal")
    atomic_write_text(path, text, backup=True)
    return path
