"""Which frames build a site twin, and their perception.

The rule is **no look-ahead**: the site twin used for a sample is built from frames recorded
before it only. Frames are ordered by the dataset's sample index (DeepSense numbers its samples
in recording order).
"""

from __future__ import annotations

from meshtwin.sitetwin.rows import rows_before

__all__ = ["perceive_rows", "rows_before", "site_twin_for_dataset"]


def perceive_rows(
    ds, rows, perception: str = "oracle", noise: str = "mild", seed: int = 0, models=None
):
    """Perception of dataset rows, as :func:`meshtwin.sample_twin.twin_for_sample` runs it.

    Parameters
    ----------
    ds : meshtwin.data.Dataset
        With its site.
    rows : sequence of int
        0-based rows.
    perception : {"oracle", "noisy", "onnx"}
        ``oracle``/``noisy`` read the ground-truth sidecars (the noisy seed of each frame is
        :func:`meshtwin.sample_twin.frame_seed` of ``seed`` and its sample index); ``onnx``
        runs ``models`` on the rows' images.
    noise : str
        Preset of the noisy backend.
    seed : int
    models : meshtwin.workflows.OnnxModelFiles, optional
        Required by ``onnx``.

    Returns
    -------
    list of PerceptionResult
    """
    from meshtwin.workflows import BuildError, _onnx_perception, read_image, sample_perception

    site = ds.site
    if site is None:
        raise BuildError(f"{ds.root}: no site.json; give the site file with --site")
    if perception in ("oracle", "noisy"):
        return [sample_perception(ds, int(r), perception, noise, seed) for r in rows]
    if perception != "onnx":
        raise BuildError(f"unknown perception backend {perception!r}; use oracle, noisy or onnx")
    backend = _onnx_perception(models, site)
    return [backend.run(read_image(ds.image_paths[int(r)][-1], site)) for r in rows]


def site_twin_for_dataset(
    ds,
    rows,
    perception: str = "oracle",
    noise: str = "mild",
    seed: int = 0,
    models=None,
    *,
    quantile: float = 0.8,
    meshing=None,
):
    """Build the site twin of a dataset from some of its rows.

    Parameters
    ----------
    ds : meshtwin.data.Dataset
    rows : sequence of int
        0-based rows to fuse (e.g. from :func:`rows_before`).
    perception, noise, seed, models
        As for :func:`perceive_rows`.
    quantile : float
        Fusion range quantile.
    meshing : MeshingConfig, optional

    Returns
    -------
    meshtwin.sitetwin.site_twin.SiteTwin
    """
    import time

    from meshtwin.sitetwin.site_twin import build_site_twin

    rows = [int(r) for r in rows]
    t0 = time.perf_counter()
    per = perceive_rows(ds, rows, perception, noise, seed, models)
    t1 = time.perf_counter()
    backend = perception if perception != "noisy" else f"noisy:{noise}"
    st = build_site_twin(
        per,
        ds.site,
        frame_indices=[int(ds.index[r]) for r in rows],
        quantile=quantile,
        meshing=meshing,
        source={"dataset": str(ds.root), "perception": backend, "site": ds.site.to_dict()},
    )
    st.provenance["timings_s"] = {"perception": t1 - t0, **st.provenance["timings_s"]}
    return st
