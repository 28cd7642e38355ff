"""Session fixtures shared by the test folders: tiny synthetic scenarios that ray trace in a few
seconds, generated once per test session."""

import dataclasses
import json

import pytest

# imported before any test module loads numpy: importing meshtwin sets its one OpenBLAS thread
import meshtwin  # noqa: F401

TINY = {
    "name": "tiny",
    "description": "three samples of a small street for the tests",
    "seen": True,
    "seed": 7,
    "num_samples": 3,
    "bs": {"latitude_deg": 33.42, "longitude_deg": -111.93, "height_m": 4.0, "heading_deg": 120.0},
    "image": {"width_px": 240, "height_px": 135, "lighting": "day"},
    "world": {
        "kind": "procedural",
        "street_length_m": 80.0,
        "num_lanes": 2,
        "num_buildings": 3,
        "num_trees": 2,
        "num_poles": 2,
        "num_parked_cars": 1,
    },
    "traffic": {
        "vehicles_per_pass": [1, 1],
        "kind_weights": {"car": 1.0},
        "pedestrians_per_pass": [0, 1],
        "escort_share": 0.0,
    },
    "ue": {"lanes": [1], "speed_mps": [8.0, 8.0], "max_azimuth_deg": 40.0},
    "radio": {"max_depth": 2, "samples_per_src": 20000},
}

EMPTY = {
    **TINY,
    "name": "empty",
    "num_samples": 4,
    "world": {
        "kind": "procedural",
        "street_length_m": 80.0,
        "num_lanes": 2,
        "num_buildings": 0,
        "num_trees": 0,
        "num_poles": 0,
        "num_parked_cars": 0,
    },
    "traffic": {"vehicles_per_pass": [0, 0], "pedestrians_per_pass": [0, 0]},
    "ue": {"lanes": [0], "speed_mps": [12.0, 12.0], "gps_noise_m": 0.0},
    "radio": {"max_depth": 1, "samples_per_src": 20000, "diffuse": False, "phase_error_deg": 0.0},
}


def write_json(path, data):
    path.write_text(json.dumps(data, indent=1))
    return path


@pytest.fixture(scope="session")
def tiny_file(tmp_path_factory):
    return write_json(tmp_path_factory.mktemp("scen") / "tiny.json", TINY)


@pytest.fixture(scope="session")
def tiny_dataset(tiny_file, tmp_path_factory):
    """The tiny scenario generated through the CLI, in-process, and its folder."""
    from meshtwin.cli import main

    out = tmp_path_factory.mktemp("tiny_out") / "tiny"
    assert main(["synth", str(tiny_file), "--out", str(out), "--workers", "1"]) == 0
    return out


@pytest.fixture(scope="session")
def tiny_ds(tiny_dataset):
    """The tiny dataset read back with :func:`meshtwin.data.read_scenario`."""
    from meshtwin.data import read_scenario

    return read_scenario(tiny_dataset)


# --- Small digital twins ----------------------------------------------------------------------

#: GPS of the world origin of the twins that :func:`make_twin` builds without a dataset [deg].
TWIN_REFERENCE_LATLON_DEG = (33.4, -111.9)

#: Default UE GPS fix of a twin built from a hand-made perception: 0.0001 deg (11 m) north [deg].
TWIN_UE_LATLON_DEG = (33.4001, -111.9)

# Overrides of make_twin per way of building; "quiet" applies to the two that run build_twin.
_BY_HAND = {
    "objects": (),
    "ue_m": (0.0, 20.0, 1.6),
    "bs": None,
    "bs_m": (0.0, 0.0, 5.0),
    "heading_deg": 0.0,
    "camera": None,
    "camera_px": (64, 36),
    "fov_deg": 110.0,
    "ground_z_m": 0.0,
    "ground_xy_m": (-60.0, 60.0, -20.0, 60.0),
    "reference_latlon_deg": TWIN_REFERENCE_LATLON_DEG,
    "ue_seen": True,
    "ue_object_id": None,
    "info": None,
}
_FROM_PERCEPTION = {
    "perception": None,
    "site": None,
    "ue_latlon_deg": TWIN_UE_LATLON_DEG,
    "meshing": None,
    "source": None,
    "quiet": True,
}
_FROM_SAMPLE = {
    "sample": None,
    "perception": None,
    "ue_antenna_height_m": None,
    "meshing": None,
    "source": None,
    "quiet": True,
}


def _default_site():
    """The site of a twin built from a perception without ``site``: the by-hand defaults (BS 5 m
    above :data:`TWIN_REFERENCE_LATLON_DEG` facing north, a 64 x 36 px camera of 110 deg, the UE
    antenna 1.6 m above the ground)."""
    from meshtwin.data.site import Site

    return Site(
        "make_twin",
        *TWIN_REFERENCE_LATLON_DEG,
        bs_height_m=5.0,
        bs_heading_deg=0.0,
        image_width_px=64,
        image_height_px=36,
        hfov_deg=110.0,
        ue_antenna_height_m=1.6,
    )


def _options(defaults: dict, overrides: dict, way: str) -> dict:
    unknown = sorted(set(overrides) - set(defaults))
    if unknown:
        raise TypeError(f"make_twin({way}): unexpected override(s) {unknown}")
    return {**defaults, **overrides}


def _bs_and_camera(o: dict):
    from meshtwin.camera import BSPose, Camera, CameraIntrinsics

    bs = o["bs"] if o["bs"] is not None else BSPose(o["bs_m"], heading_deg=o["heading_deg"])
    if o["camera"] is not None:
        return bs, o["camera"]
    return bs, Camera.on_bs(bs, CameraIntrinsics.from_fov(*o["camera_px"], o["fov_deg"]))


def _box_object(spec: dict, index: int, bs):
    """A :class:`TwinObject` from a box spec (see :func:`make_twin`)."""
    import numpy as np

    from meshtwin import geometry as g
    from meshtwin.constants import REFLECTANCE_BY_CLASS
    from meshtwin.materials import material_for_class
    from meshtwin.reconstruct.build import REFLECTOR_CLASS
    from meshtwin.reconstruct.meshing import ReconstructedMesh
    from meshtwin.twin import PointReflector, TwinObject

    keys = {"size_m", "base_m", "class_name", "material", "object_id", "reflector_m", "reflectance"}
    if not set(spec) <= keys or "size_m" not in spec:
        raise TypeError(f"make_twin: a box spec needs 'size_m' and may have {sorted(keys)}")
    cls = spec.get("class_name", "building")
    oid = int(spec.get("object_id", index + 1))
    reflector = None
    if spec.get("reflector_m") is not None:
        pos = np.asarray(spec["reflector_m"], dtype=np.float64)
        gamma = spec.get("reflectance", REFLECTANCE_BY_CLASS.get(REFLECTOR_CLASS.get(cls), 1.0))
        reflector = PointReflector(pos, float(bs.azimuth_deg(pos[None])[0]), float(gamma))
    v, f = g.box(spec["size_m"], spec.get("base_m", (0.0, 0.0, 0.0)))
    return TwinObject(
        oid,
        f"{cls}_{oid}",
        cls,
        1.0,
        spec.get("material", material_for_class(cls).name),
        np.zeros((1, 3), np.float32),
        reflector,
        ReconstructedMesh(v, f, "box"),
    )


def _built(o: dict, perception, site, ue_latlon_deg):
    import warnings

    from meshtwin.reconstruct.build import build_twin
    from meshtwin.twin import TwinWarning

    with warnings.catch_warnings():
        if o["quiet"]:
            warnings.simplefilter("ignore", TwinWarning)
        return build_twin(perception, site, ue_latlon_deg, meshing=o["meshing"], source=o["source"])


@pytest.fixture(scope="session")
def make_twin(request):
    """Factory of small digital twins: ``make_twin(**overrides) -> DigitalTwin``.

    The overrides choose one of three ways (an override the chosen way does not use is a
    ``TypeError``):

    * **By hand** (the default): no perception, no meshing, exactly the geometry given. A BS at
      ``bs_m`` (default 5 m above the origin) facing ``heading_deg`` (0: north), or ``bs`` (a
      ``BSPose``); its camera of ``camera_px`` (width, height; default 64 x 36) and ``fov_deg``
      (110), or ``camera``; the ``objects``; a ground quad over ``ground_xy_m`` (x_min, x_max,
      y_min, y_max) at height ``ground_z_m``; the UE antenna at ``ue_m`` (ENU [m]); and
      ``reference_latlon_deg``, ``ue_seen``, ``ue_object_id``, ``info`` as in ``DigitalTwin``.
      Each object is a ``TwinObject`` or a box spec, a dict with ``size_m`` (3,) and optionally
      ``base_m`` (the box's base centre, :func:`meshtwin.geometry.box`), ``class_name``
      ("building"), ``material`` (the class's default), ``object_id`` (its position + 1), and
      ``reflector_m`` (position of its point reflector; none without it) with ``reflectance``
      (its class's, 1 for a class without one). A box spec's name is ``<class_name>_<object_id>``,
      its score 1 and its points one point at the origin.
    * **From a perception** (``perception=PerceptionResult``): :func:`build_twin` on ``site``
      (a ``Site``; default the by-hand BS and camera above, at :data:`TWIN_REFERENCE_LATLON_DEG`
      with the UE antenna 1.6 m high), the UE's GPS fix ``ue_latlon_deg`` (default
      :data:`TWIN_UE_LATLON_DEG`), ``meshing``, ``source``.
    * **From a sample** (``sample=row``): :func:`build_twin` on the oracle perception of row
      ``row`` of the tiny synthetic dataset (``tiny_ds``, generated on first use), with its site
      and the row's UE GPS fix; ``perception`` replaces the oracle's, ``ue_antenna_height_m``
      replaces the site's; ``meshing``, ``source``.

    ``quiet=True`` (default) silences the ``TwinWarning`` warnings of build_twin ("UE not seen",
    ...); with ``quiet=False`` they reach the caller.
    """

    def factory(**overrides):
        import numpy as np

        from meshtwin import geometry as g
        from meshtwin.reconstruct.meshing import ReconstructedMesh
        from meshtwin.twin import DigitalTwin

        if overrides.get("sample") is not None:
            o = _options(_FROM_SAMPLE, overrides, "sample=")
            from meshtwin.perception.oracle import oracle_perception

            ds = request.getfixturevalue("tiny_ds")
            row = int(o["sample"])
            k = ds.site.camera.intrinsics
            per = o["perception"]
            if per is None:
                per = oracle_perception(ds.sidecar_paths[row], (k.height_px, k.width_px))
            height = o["ue_antenna_height_m"]
            site = ds.site
            if height is not None:
                site = dataclasses.replace(site, ue_antenna_height_m=height)
            return _built(o, per, site, ds.ue_latlon_deg[row, 0])
        if overrides.get("perception") is not None:
            o = _options(_FROM_PERCEPTION, overrides, "perception=")
            site = o["site"] if o["site"] is not None else _default_site()
            return _built(o, o["perception"], site, o["ue_latlon_deg"])
        o = _options(_BY_HAND, overrides, "by hand")
        bs, cam = _bs_and_camera(o)
        objects = tuple(
            spec if not isinstance(spec, dict) else _box_object(spec, i, bs)
            for i, spec in enumerate(o["objects"])
        )
        x0, x1, y0, y1 = o["ground_xy_m"]
        z = o["ground_z_m"]
        gv, gf = g.quad([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
        return DigitalTwin(
            objects,
            ReconstructedMesh(gv, gf, "plane"),
            cam,
            bs,
            np.asarray(o["reference_latlon_deg"], dtype=np.float64),
            np.asarray(o["ue_m"], dtype=np.float64),
            bool(o["ue_seen"]),
            o["ue_object_id"],
            dict(o["info"] or {}),
        )

    return factory
