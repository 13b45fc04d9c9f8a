"""What the classifiers see: which quantities make a static gesture's vector, what a dynamic
gesture's frames hold, and to how many frames it is resampled.

In YAML (every field optional; the defaults are the paper's)::

    sg: [acc, euler]        # eq. 10-11: all accelerations, then all Euler angles
    dg: arm_vectors         # eq. 12; or ``channels``: the layout's raw acc and gyr channels
    eta: 42                 # eta' of eq. 13; or ``auto``: the shortest training gesture
    arms: {torso: torso, right_upper_arm: right_upper_arm, right_forearm: right_forearm,
           left_upper_arm: left_upper_arm, left_forearm: left_forearm}

``arms`` maps the body parts of the arm model to the layout's site names (technaid-5's by
default). ``euler`` and ``quat`` come from any site with an orientation (quat or euler).
:func:`layout_spec` fits a spec to a layout that lacks what it needs (acc and gyr, raw channels).
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from pipeline.errors import UserError
from pipeline.frames import QUANTITY_AXES
from pipeline.layout import Channel, Layout, Site

DG_KINDS = ("arm_vectors", "channels")
ORIENTATION = ("quat", "euler")
#: The arm segments in eq. 12's order (o_a1, o_a2, o_f1, o_f2).
SEGMENTS = ("right_upper_arm", "left_upper_arm", "right_forearm", "left_forearm")
#: The SG vector of a layout that lacks what the configured one needs (no orientation): its raw quantities.
RAW_SG = ("acc", "gyr")


@dataclass(frozen=True)
class ArmSites:
    """The site of each body part of the arm model."""

    torso: str = "torso"
    right_upper_arm: str = "right_upper_arm"
    right_forearm: str = "right_forearm"
    left_upper_arm: str = "left_upper_arm"
    left_forearm: str = "left_forearm"


def quantity_axes(site: Site, quantity: str) -> tuple[str, ...]:
    """The axes of ``quantity`` the site provides; orientations from either quat or euler."""
    if quantity in ORIENTATION:
        return QUANTITY_AXES[quantity] if any(site.has(q) for q in ORIENTATION) else ()
    return site.axes(quantity)


def dg_channels(layout: Layout) -> tuple[Channel, ...]:
    """The acc and gyr channels of ``layout``, in layout order (``dg: channels``)."""
    return tuple(c for c in layout.channels if c.quantity in ("acc", "gyr"))


def _fail(source: str, name: str, why: str) -> UserError:
    return UserError(f"{source}: field '{name}': {why}")


@dataclass(frozen=True)
class FeatureSpec:
    sg: tuple[str, ...] = ("acc", "euler")
    dg: str = "arm_vectors"
    eta: int | str = 42
    arms: ArmSites = field(default_factory=ArmSites)

    @classmethod
    def from_dict(cls, data: Any, source: str = "feature spec") -> FeatureSpec:
        """Parse the YAML form; errors name the offending field."""
        data = {} if data is None else data
        if not isinstance(data, dict):
            raise UserError(f"{source}: a feature spec is a mapping with sg, dg, eta and arms")
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise _fail(source, unknown[0], f"unknown field (expected {', '.join(known)})")
        sg = data.get("sg", list(cls.sg))
        if not isinstance(sg, list) or not sg or any(not isinstance(q, str) or q not in QUANTITY_AXES for q in sg):
            raise _fail(source, "sg", f"a list of quantities from {', '.join(QUANTITY_AXES)}, got {sg!r}")
        if len(set(sg)) != len(sg):
            raise _fail(source, "sg", "a quantity is listed twice")
        dg = data.get("dg", cls.dg)
        if dg not in DG_KINDS:
            raise _fail(source, "dg", f"one of {', '.join(DG_KINDS)}, got {dg!r}")
        eta = data.get("eta", cls.eta)
        if eta != "auto" and (isinstance(eta, bool) or not isinstance(eta, int) or eta < 2):
            raise _fail(source, "eta", f"a whole number >= 2 or 'auto', got {eta!r}")
        arms = data.get("arms") or {}
        if not isinstance(arms, dict):
            raise _fail(source, "arms", "a mapping of body part to site name")
        parts = [f.name for f in fields(ArmSites)]
        for part, site in arms.items():
            if part not in parts:
                raise _fail(source, f"arms.{part}", f"unknown body part (expected {', '.join(parts)})")
            if not isinstance(site, str) or not site:
                raise _fail(source, f"arms.{part}", f"a site name, got {site!r}")
        return cls(tuple(sg), dg, eta, ArmSites(**arms))

    def to_dict(self) -> dict[str, Any]:
        """The YAML form, fully spelled out; ``from_dict(to_dict())`` is the identity."""
        return {"sg": list(self.sg), "dg": self.dg, "eta": self.eta, "arms": asdict(self.arms)}

    def problem(self, layout: Layout, kind: str) -> str | None:
        """Why ``layout`` can't provide this spec's vectors of ``kind`` (sg or dg), naming the field
        and the site or quantity; None if it can."""
        if kind == "sg":
            for q in self.sg:
                if not any(quantity_axes(s, q) for s in layout.sites):
                    needs = "an orientation (quat or euler)" if q in ORIENTATION else q
                    return f"feature spec: field 'sg': {q} needs a site with {needs}; layout {layout.name!r} has none"
            return None
        if self.dg == "channels" and not dg_channels(layout):
            return f"feature spec: field 'dg': channels needs acc or gyr channels; layout {layout.name!r} has none"
        if self.dg == "arm_vectors":
            for part, site in asdict(self.arms).items():
                if site not in layout.site_names:
                    return (f"feature spec: field 'arms.{part}': dg arm_vectors needs site {site!r}, "
                            f"which layout {layout.name!r} lacks (sites: {', '.join(layout.site_names)})")
                if not quantity_axes(layout.site(site), "quat"):
                    return (f"feature spec: field 'arms.{part}': dg arm_vectors needs an orientation "
                            f"(quat or euler) on site {site!r}, which layout {layout.name!r} lacks")
        return None

    def check(self, layout: Layout, kinds: tuple[str, ...] = ("sg", "dg")) -> None:
        """Raise a UserError naming the field and the site or quantity if ``layout`` can't provide this
        spec's vectors of ``kinds``."""
        for kind in kinds:
            why = self.problem(layout, kind)
            if why:
                raise UserError(why)

    def sg_groups(self, layout: Layout) -> tuple[tuple[str, str, tuple[str, ...]], ...]:
        """(site, quantity, axes) of the static vector in order: quantity by quantity, sites in layout order."""
        self.check(layout, ("sg",))
        return tuple((s.name, q, quantity_axes(s, q)) for q in self.sg for s in layout.sites if quantity_axes(s, q))

    def sg_names(self, layout: Layout) -> tuple[str, ...]:
        """Names of the static vector (eq. 11): ``<site>.<quantity>.<axis>``."""
        return tuple(f"{site}.{q}.{a}" for site, q, axes in self.sg_groups(layout) for a in axes)

    def dg_names(self, layout: Layout) -> tuple[str, ...]:
        """Names of one dynamic frame: eq. 12's ``<site>.dir.<axis>`` of (o_a1, o_a2, o_f1, o_f2), or the channels."""
        self.check(layout, ("dg",))
        if self.dg == "channels":
            return tuple(c.name for c in dg_channels(layout))
        return tuple(f"{getattr(self.arms, seg)}.dir.{a}" for seg in SEGMENTS for a in "xyz")


def layout_spec(layout: Layout, spec: FeatureSpec, explicit: Collection[str] = ()) -> FeatureSpec:
    """``spec`` (params.yaml's dataset section, or options) fitted to ``layout``: each kind (sg, dg)
    not in ``explicit`` (given on the command line) that the layout cannot provide becomes what it
    can, the layout's acc and gyr as the SG vector (``RAW_SG``) and its raw channels as DG frames,
    so a layout without orientation needs no flags. Explicit kinds are kept: :meth:`FeatureSpec.check`
    then says what the layout lacks."""
    if "sg" not in explicit and spec.problem(layout, "sg"):
        raw = tuple(q for q in RAW_SG if any(s.has(q) for s in layout.sites))
        spec = replace(spec, sg=raw or spec.sg)
    if "dg" not in explicit and spec.problem(layout, "dg") and dg_channels(layout):
        spec = replace(spec, dg="channels")
    return spec
