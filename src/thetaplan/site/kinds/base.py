"""The obstacle kind protocol and its registry (docs/architecture.md, "A new obstacle kind").

A kind is one class that knows, for the obstacles of its pydantic ``model``:

- its schema: ``model``, told apart from the other kinds in a file by the key ``key`` (pydantic's discriminator
  tag ``tag``), and :meth:`~ObstacleKind.problem`, the cross-field rule of one obstacle;
- its rows for both cost kernels: :meth:`~ObstacleKind.kernel_shape`, a cylinder or a prism, the two shapes the
  numpy and numba kernels evaluate (eqs. (12)-(18) and the exact model; docs/model.md) and that the corridor graph
  and the lower bound are built from;
- its exact clearance to segments and the points it holds: :meth:`~ObstacleKind.batch`, vectorised over the
  obstacles of the kind, which the validity checker (:mod:`thetaplan.site.validity`) asks;
- its footprint for plots, the viewer, the map exports and the geofence: :meth:`~ObstacleKind.footprint`,
  :meth:`~ObstacleKind.circle`, :meth:`~ObstacleKind.properties`.

An input form (an obstacle given in lat/lon) has the schema only and :meth:`~ObstacleKind.to_local`: loading turns
it into an obstacle of a local kind. :func:`register_kind` adds a kind; the scenario schema is rebuilt to accept it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Callable, ClassVar, Protocol, Union

import numpy as np
from pydantic import BaseModel, Discriminator, Tag

if TYPE_CHECKING:
    import shapely

    from thetaplan.site.geodesy import LocalFrame
    from thetaplan.site.mapfiles import MapObstacle


class ObstacleBatch(Protocol):
    """The obstacles of one kind, prepared once per scenario for the validity checker."""

    def clearances(self, a: np.ndarray, b: np.ndarray, inflate: float) -> np.ndarray:
        """Exact surface clearance of each segment ``a → b`` (``(..., 3)`` each) to each obstacle, ``(..., K_b)``:
        below ``inflate`` (the UAV's radius, or radius + margin) means a collision; ``inf`` where the segment passes
        wholly above or below the obstacle grown by ``inflate``."""

    def contains(self, p: np.ndarray, margin: float) -> np.ndarray:
        """Mask ``(K_b,)`` of the obstacles that hold the point ``p`` ``(3,)`` once grown by ``margin``."""


class ObstacleKind:
    """Base of every obstacle kind; a local kind overrides the geometry, an input form only :meth:`to_local`."""

    tag: ClassVar[str]  # pydantic's discriminator tag, and the kind's name
    key: ClassVar[str]  # the key that tells an entry of this kind in a scenario file
    form: ClassVar[str]  # how an entry looks, for the error of an entry of no kind
    model: ClassVar[type[BaseModel]]
    local: ClassVar[bool] = True  # False: an input form, turned into a local kind's obstacle when loaded

    def to_local(self, ob: Any, frame: "LocalFrame") -> "MapObstacle":
        """An input form's obstacle in local metres (:class:`~thetaplan.site.mapfiles.MapObstacle`)."""
        raise NotImplementedError(f"obstacle kind {self.tag!r} is local already")

    def problem(self, ob: Any, diagonal: float) -> tuple[str, str] | None:
        """The field (below the entry) and the problem, if ``ob`` is not upright or is larger than the site
        (``diagonal``: the bounds' horizontal diagonal, m)."""
        if ob.top <= ob.base:
            return "top", f"top {ob.top} must be above the base {ob.base}"
        return None

    def kernel_shape(self, ob: Any) -> BaseModel:
        """The cylinder or prism the cost kernels evaluate for ``ob`` (it contains ``ob``)."""
        raise NotImplementedError

    def batch(self, obstacles: list[Any]) -> ObstacleBatch:
        raise NotImplementedError

    def footprint(self, ob: Any, inflate: float = 0.0, quad_segs: int = 16) -> "shapely.Polygon":
        """``ob``'s horizontal footprint grown by ``inflate`` (shapely's buffer, round joins); a disc is shapely's
        inscribed polygon of 4·``quad_segs`` sides."""
        raise NotImplementedError

    def circle(self, ob: Any) -> tuple[np.ndarray, float] | None:
        """Centre ``(2,)`` and radius if the footprint is a disc (drawn and fenced as a circle), else None."""
        return None

    def properties(self, ob: Any) -> dict[str, Any]:
        """What the map exports say of ``ob``'s shape (GeoJSON properties)."""
        return {"shape": self.tag}

    def describe(self, ob: Any) -> str:
        """The same in words (KML descriptions)."""
        return self.tag + (f" {ob.name}" if ob.name else "")


KINDS: dict[str, ObstacleKind] = {}  # by tag, in the order registered
_BY_MODEL: dict[type, ObstacleKind] = {}
_LISTENERS: list[Callable[[], None]] = []


def register_kind(kind: ObstacleKind) -> ObstacleKind:
    """Add ``kind`` to the registry (its tag and key unused so far) and rebuild the schemas that list the kinds."""
    if kind.tag in KINDS or any(k.key == kind.key for k in KINDS.values()):
        raise ValueError(f"obstacle kind {kind.tag!r} or its key {kind.key!r} is registered already")
    KINDS[kind.tag] = kind
    _BY_MODEL[kind.model] = kind
    for listener in _LISTENERS:
        listener()
    return kind


def unregister_kind(tag: str) -> None:
    """Remove a kind (tests that register one of their own)."""
    kind = KINDS.pop(tag)
    del _BY_MODEL[kind.model]
    for listener in _LISTENERS:
        listener()


def on_register(listener: Callable[[], None]) -> None:
    """Call ``listener`` after every change of the registry (the scenario schema rebuilds itself)."""
    _LISTENERS.append(listener)


def kind_of(ob: Any) -> ObstacleKind:
    """The kind of an obstacle model instance."""
    return _BY_MODEL[type(ob)]


def _tag(value: Any) -> str | None:
    """The tag of an obstacle entry, by its distinguishing key (pydantic's discriminator)."""
    if isinstance(value, BaseModel):
        return kind_of(value).tag
    if isinstance(value, dict):
        return next((k.tag for k in KINDS.values() if k.key in value), None)
    return None


def obstacle_entry() -> Any:
    """The annotation of one entry of ``obstacles``: the registered kinds' models, told apart by their keys."""
    tagged = tuple(Annotated[k.model, Tag(k.tag)] for k in KINDS.values())
    return Annotated[Union[tagged], Discriminator(_tag)]  # noqa: UP007 (a Union built from a tuple)


def forms() -> str:
    """The forms of an entry, for the error of an entry of no kind."""
    shown = [k.form for k in KINDS.values()]
    return "expected " + (", ".join(shown[:-1]) + " or " + shown[-1] if len(shown) > 1 else shown[0])
