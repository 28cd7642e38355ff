"""Installation self-check: libLLVM, imports, and one Sionna RT trace against an analytic answer.

The trace is a 40 x 10 m metal wall in the plane y = 10 m, a transmitter at (0, 0, 2) m and a
receiver at (10, 0, 2) m, both isotropic, at 60 GHz. The line of sight must arrive after
10 m / c with the free-space power (lambda / (4 pi d))^2; the wall's specular reflection comes from
the mirror image of the receiver (10, 20, 2) m: departure azimuth atan2(20, 10) = 63.43 deg, a
delay of sqrt(500) m / c and the free-space power over sqrt(500) m times the metal's Fresnel
power reflection coefficient (:func:`metal_reflection_power`; the vertical field is perpendicular
to the horizontal plane of incidence). The trace, JIT compilation included, must also finish
within :data:`TRACE_TIME_LIMIT_S`. Sionna, Mitsuba and Dr.Jit are imported only inside
:func:`run_selfcheck`.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import time

import numpy as np

from meshtwin import _llvm
from meshtwin.constants import CARRIER_FREQUENCY_HZ, SPEED_OF_LIGHT_M_S, WAVELENGTH_M

__all__ = ["TRACE_TIME_LIMIT_S", "CheckResult", "metal_reflection_power", "run_selfcheck"]

#: The longest the analytic trace may take, JIT compilation included [s]; a slower one means a
#: Dr.Jit back end far off its normal speed (it takes well under 10 s on a 2-core machine).
TRACE_TIME_LIMIT_S = 60.0

#: ITU-R P.2040 metal: relative permittivity and conductivity [S/m] (frequency-independent).
_METAL_PERMITTIVITY, _METAL_CONDUCTIVITY_S_PER_M = 1.0, 1.0e7
_EPSILON_0_F_PER_M = 8.8541878128e-12

#: Distribution name -> module imported to prove it works (None: Sionna's trace imports it).
_PACKAGES = {
    "numpy": "numpy",
    "scipy": "scipy",
    "sionna-rt": None,
    "mitsuba": None,
    "drjit": None,
    "trimesh": "trimesh",
    "open3d": "open3d",
    "onnxruntime": "onnxruntime",
    "Pillow": "PIL.Image",
    "matplotlib": "matplotlib",
    "tqdm": "tqdm",
    "torch": "torch",
}


@dataclasses.dataclass(frozen=True)
class CheckResult:
    """One line of the self-check: a name, whether it passed, and what was seen."""

    name: str
    ok: bool
    detail: str


def _versions() -> list[CheckResult]:
    out = []
    for pkg, module in _PACKAGES.items():
        try:
            version = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            optional = pkg == "torch"
            out.append(
                CheckResult(
                    f"package {pkg}",
                    optional,
                    "not installed" + (" (optional: extra 'e2e')" if optional else ""),
                )
            )
            continue
        try:
            if module is not None:
                importlib.import_module(module)
        except Exception as err:  # a broken install: report what the import said
            out.append(CheckResult(f"package {pkg}", False, f"{version}: import failed: {err}"))
            continue
        out.append(CheckResult(f"package {pkg}", True, version))
    return out


def metal_reflection_power(cos_incidence: float, frequency_hz: float) -> float:
    """|Gamma_TE|^2 of the ITU metal half-space (field perpendicular to the plane of incidence).

    Parameters
    ----------
    cos_incidence : float
        Cosine of the angle between the incoming ray and the surface normal.
    frequency_hz : float

    Returns
    -------
    float
        Reflected over incident power (linear), just below 1 for a good conductor.
    """
    eta = _METAL_PERMITTIVITY - 1j * _METAL_CONDUCTIVITY_S_PER_M / (
        _EPSILON_0_F_PER_M * 2 * np.pi * frequency_hz
    )
    root = np.sqrt(eta - (1.0 - cos_incidence**2))
    return float(abs((cos_incidence - root) / (cos_incidence + root)) ** 2)


def _trace_check() -> list[CheckResult]:
    from meshtwin._sionna import import_sionna_rt

    rt = import_sionna_rt()
    import mitsuba as mi

    t0 = time.perf_counter()
    props = mi.Properties()
    props["face_normals"] = True
    vertices = np.array([[-20, 10, 0], [20, 10, 0], [20, 10, 10], [-20, 10, 10]], np.float32)
    faces = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)
    mesh = mi.Mesh("wall", 4, 2, props=props, has_vertex_normals=False, has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(vertices.ravel())
    params["faces"] = mi.UInt(faces.ravel())
    params.update()
    scene = rt.Scene()
    metal = rt.ITURadioMaterial("mat-selfcheck-metal", "metal", thickness=0.1)
    scene.edit(add=[rt.SceneObject(mi_mesh=mesh, name="wall", radio_material=metal)])
    scene.frequency = CARRIER_FREQUENCY_HZ
    scene.tx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    scene.rx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    scene.add(rt.Transmitter("tx", position=[0.0, 0.0, 2.0]))
    scene.add(rt.Receiver("rx", position=[10.0, 0.0, 2.0]))
    paths = rt.PathSolver()(
        scene,
        max_depth=1,
        los=True,
        specular_reflection=True,
        diffuse_reflection=False,
        refraction=False,
        synthetic_array=True,
        samples_per_src=10_000,
        seed=1,
    )
    tau_s = paths.tau.numpy().ravel()
    phi_deg = np.degrees(paths.phi_t.numpy().ravel())
    a = paths.a[0].numpy().ravel() + 1j * paths.a[1].numpy().ravel()
    valid = paths.valid.numpy().ravel().astype(bool)
    elapsed = time.perf_counter() - t0
    if valid.sum() != 2:
        return [CheckResult("sionna trace", False, f"expected 2 paths, got {int(valid.sum())}")]
    order = np.argsort(tau_s[valid])
    tau, phi, power = tau_s[valid][order], phi_deg[valid][order], np.abs(a[valid][order]) ** 2
    return _compare_with_analytic(tau, phi, power, elapsed)


def _compare_with_analytic(tau_s, phi_deg, power, elapsed_s: float) -> list[CheckResult]:
    """The check lines of the two traced paths (LoS first) against the analytic answer.

    Parameters
    ----------
    tau_s, phi_deg, power : ndarray, shape (2,)
        Delays [s], departure azimuths [deg] and powers (linear) of the LoS and the reflection.
    elapsed_s : float
        Time the trace took [s].
    """
    d_los, d_ref = 10.0, float(np.sqrt(500.0))
    los_power = (WAVELENGTH_M / (4 * np.pi * d_los)) ** 2
    gamma2 = metal_reflection_power(20.0 / d_ref, CARRIER_FREQUENCY_HZ)
    ref_power = gamma2 * (WAVELENGTH_M / (4 * np.pi * d_ref)) ** 2
    checks = [
        ("LoS delay [ns]", tau_s[0] * 1e9, d_los / SPEED_OF_LIGHT_M_S * 1e9, 1e-3),
        ("LoS power [dB]", 10 * np.log10(power[0]), 10 * np.log10(los_power), 0.05),
        ("reflection delay [ns]", tau_s[1] * 1e9, d_ref / SPEED_OF_LIGHT_M_S * 1e9, 1e-3),
        ("reflection azimuth [deg]", phi_deg[1], np.degrees(np.arctan2(20.0, 10.0)), 0.1),
        ("reflection power [dB]", 10 * np.log10(power[1]), 10 * np.log10(ref_power), 0.1),
    ]
    out = [
        CheckResult(f"sionna {name}", abs(got - want) <= tol, f"{got:.4f} (analytic {want:.4f})")
        for name, got, want, tol in checks
    ]
    out.append(
        CheckResult(
            "sionna trace time",
            elapsed_s <= TRACE_TIME_LIMIT_S,
            f"{elapsed_s:.2f} s (includes JIT compile; limit {TRACE_TIME_LIMIT_S:.0f} s)",
        )
    )
    from meshtwin._sionna import DEVICE_ENV_VAR, rt_variant

    out.append(
        CheckResult("sionna device", True, f"Mitsuba variant {rt_variant()} ({DEVICE_ENV_VAR})")
    )
    return out


def run_selfcheck(trace: bool = True) -> list[CheckResult]:
    """Run the installation checks.

    Parameters
    ----------
    trace : bool
        Also ray trace the analytic wall scene with Sionna RT (a few seconds).

    Returns
    -------
    list of CheckResult
    """
    st = _llvm.status()
    try:
        path = _llvm.require_usable_llvm(st)
        results = [CheckResult("libLLVM for Dr.Jit", True, f"{path} (source: {st.source})")]
    except _llvm.LLVMNotFoundError as err:
        return [CheckResult("libLLVM for Dr.Jit", False, str(err)), *_versions()]
    results += _versions()
    if trace:
        try:
            results += _trace_check()
        except Exception as err:  # report, don't crash: this is a diagnostic
            results.append(CheckResult("sionna trace", False, f"{type(err).__name__}: {err}"))
    return results
