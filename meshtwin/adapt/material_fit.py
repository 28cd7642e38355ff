"""Material calibration: fit per-class radio materials and gains through Sionna RT's gradients.

Beyond the paper's black-box map M, this adapts the twin physically: for every object class of
the calibration twins it fits the relative permittivity eps_r, the conductivity sigma [S/m], the
scattering coefficient S and a gain g [dB] on every path that touches an object of the class, so
that the mesh simulator's beam powers match the measured ones. The loss is the mean squared
difference of the beam-power *shapes* in dB (each sample's mean dB removed on both sides: the
twin's path gains and the measured mW differ by the unknown transmit power and cable losses):

    L = mean_n mean_k ((P_sim,nk - <P_sim,n>) - (P_meas,nk - <P_meas,n>))^2,   P in dB.

Parameters are optimised with Adam in unconstrained form (eps_r = 1 + exp(u), sigma = exp(v),
S = sigmoid(w), gain in dB) through ``PathSolver`` with ``loop_mode = "evaluated"`` (see
``docs/notes/sionna-rt-2.2-on-cpu.md`` §6). Every Dr.Jit / Mitsuba object stays inside this
module; results are NumPy.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from meshtwin import _rt
from meshtwin._io import atomic_write
from meshtwin._sionna import import_sionna_rt
from meshtwin.adapt.linear import MIN_CALIBRATION_SAMPLES, CalibrationError
from meshtwin.beams.codebook import Codebook
from meshtwin.constants import CARRIER_FREQUENCY_HZ
from meshtwin.materials import MATERIALS, RadioMaterialSpec

__all__ = ["CalibrationSample", "MaterialFit", "fit_materials"]

#: Power floor added before taking dB [linear] (far below any beam power of interest).
_DB_FLOOR = 1e-30


@dataclasses.dataclass(frozen=True)
class CalibrationSample:
    """One calibration sample: a twin and the beam powers measured at its UE position.

    Attributes
    ----------
    twin : DigitalTwin
    measured_powers : ndarray, shape (num_beams,)
        Linear L2 powers (NaN entries are ignored).
    """

    twin: object
    measured_powers: NDArray


@dataclasses.dataclass(frozen=True)
class MaterialFit:
    """Fitted per-class materials and gains.

    Attributes
    ----------
    classes : tuple of str
    materials : dict of class -> RadioMaterialSpec
        Fitted parameters (name ``fitted-<class>``).
    gain_db : dict of class -> float
    initial : dict of class -> RadioMaterialSpec
    loss_curve : ndarray, shape (iterations,)
        Loss [dB^2] before each step.
    summary : dict
    """

    classes: tuple[str, ...]
    materials: dict
    gain_db: dict
    initial: dict
    loss_curve: NDArray
    summary: dict

    def to_dict(self) -> dict:
        """JSON-ready report."""

        def spec(m: RadioMaterialSpec) -> dict:
            return {
                "relative_permittivity": m.relative_permittivity,
                "conductivity_s_per_m": m.conductivity_s_per_m,
                "scattering_coefficient": m.scattering_coefficient,
            }

        return {
            "classes": list(self.classes),
            "fitted": {
                c: {**spec(self.materials[c]), "gain_db": self.gain_db[c]} for c in self.classes
            },
            "initial": {c: spec(self.initial[c]) for c in self.classes},
            "loss_curve_db2": self.loss_curve.tolist(),
            "summary": self.summary,
        }

    def save(self, path: str | Path) -> Path:
        """Write the report as JSON (atomically)."""
        p = Path(path)
        with atomic_write(p) as f:
            json.dump(self.to_dict(), f, indent=1)
        return p


class _Problem:
    """The Dr.Jit side: scenes, trainable parameters and the differentiable loss."""

    def __init__(self, samples, l2: Codebook, classes, initial, config: _rt.TraceConfig):
        rt = import_sionna_rt()
        import drjit as dr
        import mitsuba as mi

        self.rt, self.dr, self.mi = rt, dr, mi
        self.classes = classes
        self.config = config
        self.w_re = [
            mi.Float(np.ascontiguousarray(l2.weights[:, n].real))
            for n in range(l2.weights.shape[1])
        ]
        self.w_im = [
            mi.Float(np.ascontiguousarray(l2.weights[:, n].imag))
            for n in range(l2.weights.shape[1])
        ]
        self.num_antennas = l2.weights.shape[1]
        self.num_beams = l2.num_beams
        self.opt = mi.ad.Adam(lr=0.05)
        for c in classes:
            m = initial[c]
            self.opt[f"{c}.u"] = mi.Float(np.log(max(m.relative_permittivity - 1.0, 1e-3)))
            self.opt[f"{c}.v"] = mi.Float(np.log(max(m.conductivity_s_per_m, 1e-6)))
            s = float(np.clip(m.scattering_coefficient, 1e-3, 1 - 1e-3))
            self.opt[f"{c}.w"] = mi.Float(np.log(s / (1 - s)))
            self.opt[f"{c}.g"] = mi.Float(0.0)
        self.items = []
        for sample in samples:
            objects = sample.twin.radio_objects()
            rts = _rt.build_rt_scene(objects, num_antennas=self.num_antennas)
            mats = {}
            for o in objects:
                if o.class_name not in mats:
                    mats[o.class_name] = rt.RadioMaterial(f"fit-{o.class_name}", thickness=0.1)
                rts.scene.get(o.name).radio_material = mats[o.class_name]
            lut = np.full(max(rts.id_to_index) + 2, len(classes), dtype=np.uint32)
            for oid, idx in rts.id_to_index.items():
                lut[oid] = classes.index(objects[idx].class_name)
            tx, rx = rts.scene.get(_rt.TX_NAME), rts.scene.get(_rt.RX_NAME)
            ue = sample.twin.ue_position_m
            bs = sample.twin.bs
            tx.position = mi.Point3f(*(float(c) for c in ue))
            rx.position = mi.Point3f(*(float(c) for c in bs.position_m))
            rx.orientation = mi.Point3f(float(np.radians(90.0 - bs.heading_deg)), 0.0, 0.0)
            meas = np.asarray(sample.measured_powers, dtype=np.float64)
            ok = np.isfinite(meas) & (meas > 0)
            db = 10 * np.log10(np.where(ok, meas, 1.0))
            target = np.where(ok, db - db[ok].mean(), 0.0)
            self.items.append(
                (rts, mats, mi.UInt(lut), mi.Float(target), mi.Float(ok.astype(float)))
            )

    def params(self, c: str):
        dr = self.dr
        eps = 1.0 + dr.exp(self.opt[f"{c}.u"])
        sigma = dr.exp(self.opt[f"{c}.v"])
        s = 1.0 / (1.0 + dr.exp(-self.opt[f"{c}.w"]))
        return eps, sigma, s, self.opt[f"{c}.g"]

    def sample_loss(self, k: int):
        dr, mi = self.dr, self.mi
        rts, mats, lut, target, ok = self.items[k]
        for c, mat in mats.items():
            eps, sigma, s, _ = self.params(c)
            mat.relative_permittivity = eps
            mat.conductivity = sigma
            mat.scattering_coefficient = s
        solver = self.rt.PathSolver()
        solver.loop_mode = "evaluated"
        cfg = self.config
        paths = solver(
            rts.scene,
            max_depth=cfg.max_depth,
            samples_per_src=cfg.samples_per_src,
            max_num_paths_per_src=10**6,
            synthetic_array=True,
            los=True,
            specular_reflection=True,
            diffuse_reflection=cfg.diffuse,
            refraction=False,
            diffraction=cfg.diffraction,
            seed=cfg.seed,
        )
        a_re, a_im = paths.a
        n_paths = a_re.shape[-1]
        if n_paths == 0:
            return None
        valid = paths.valid.numpy().reshape(-1).astype(float)
        tau = paths.tau.numpy().reshape(-1).astype(np.float64)
        tmin = tau[valid > 0].min() if np.any(valid > 0) else 0.0
        phase = -2 * np.pi * CARRIER_FREQUENCY_HZ * (tau - tmin)
        c_ph = mi.Float(np.cos(phase) * valid)
        s_ph = mi.Float(np.sin(phase) * valid)
        # per-path gain: product over bounces of 10^(g/20) of the class hit
        gains = dr.zeros(mi.Float, n_paths) + 1.0
        ids = paths.objects.array
        depth = paths.objects.shape[0]
        g_table = [self.params(c)[3] for c in self.classes]
        for d in range(depth):
            obj = dr.gather(mi.UInt, ids, dr.arange(mi.UInt, n_paths) + d * n_paths)
            safe = dr.select(obj < dr.width(lut), obj, dr.width(lut) - 1)
            cls = dr.gather(mi.UInt, lut, safe)
            g = dr.zeros(mi.Float, n_paths)
            for j, gj in enumerate(g_table):
                g = dr.select(cls == j, gj, g)
            gains *= dr.power(10.0, g / 20.0)
        ar, ai = a_re.array, a_im.array  # index n * n_paths + p
        y_re = dr.zeros(mi.Float, self.num_beams)
        y_im = dr.zeros(mi.Float, self.num_beams)
        idx = dr.arange(mi.UInt, n_paths)
        for n in range(self.num_antennas):
            pr = dr.gather(mi.Float, ar, idx + n * n_paths) * gains
            pi = dr.gather(mi.Float, ai, idx + n * n_paths) * gains
            h_re = dr.sum(pr * c_ph - pi * s_ph)
            h_im = dr.sum(pr * s_ph + pi * c_ph)
            y_re += self.w_re[n] * h_re + self.w_im[n] * h_im
            y_im += self.w_re[n] * h_im - self.w_im[n] * h_re
        power = y_re * y_re + y_im * y_im
        db = 10.0 * dr.log(power + _DB_FLOOR) / np.log(10.0)
        n_ok = dr.sum(ok)
        centred = db - dr.sum(db * ok) / n_ok
        return dr.sum(dr.square(centred - target) * ok) / n_ok

    def current(self):
        out = {}
        for c in self.classes:
            eps, sigma, s, g = self.params(c)
            out[c] = (float(eps[0]), float(sigma[0]), float(s[0]), float(g[0]))
        return out


def fit_materials(
    samples: Sequence[CalibrationSample],
    l2: Codebook,
    iterations: int = 30,
    learning_rate: float = 0.05,
    max_depth: int = 1,
    samples_per_src: int = 20_000,
    diffuse: bool = True,
    fit_gain: bool = True,
    seed: int = 1,
) -> MaterialFit:
    """Fit per-class materials and gains on calibration samples (see the module docstring).

    Parameters
    ----------
    samples : sequence of CalibrationSample
    l2 : Codebook
        The codebook of the measurements (weights needed).
    iterations : int
        Adam steps; each step evaluates every sample once.
    learning_rate : float
        Adam learning rate on the unconstrained parameters.
    max_depth, samples_per_src, diffuse : path solver settings of the fit.
    fit_gain : bool
        Also fit the per-class gains (else they stay 0 dB).
    seed : int

    Returns
    -------
    MaterialFit
    """
    if l2.weights is None:
        raise CalibrationError("material calibration needs a codebook with weights")
    usable = [s for s in samples if np.sum(np.isfinite(s.measured_powers)) >= 2]
    if len(usable) < 1:
        raise CalibrationError("no calibration sample has measured powers")
    for s in usable:
        if len(s.measured_powers) != l2.num_beams:
            raise CalibrationError(
                f"calibration powers have {len(s.measured_powers)} beams, the codebook "
                f"{l2.num_beams} (measurements from another codebook?)"
            )
    classes = tuple(sorted({o.class_name for s in usable for o in s.twin.radio_objects()}))
    initial = {}
    for c in classes:
        names = {o.material for s in usable for o in s.twin.radio_objects() if o.class_name == c}
        initial[c] = MATERIALS[sorted(names)[0]]
    config = _rt.TraceConfig(
        max_depth=max_depth,
        samples_per_src=samples_per_src,
        diffuse=diffuse,
        diffraction=False,
        seed=seed,
    )
    t0 = time.perf_counter()
    prob = _Problem(usable, l2, classes, initial, config)
    prob.opt.set_learning_rate(learning_rate)
    dr = prob.dr
    losses = []
    skipped = 0
    for _ in range(int(iterations)):
        total = 0.0
        count = 0
        for k in range(len(prob.items)):
            loss = prob.sample_loss(k)
            if loss is None:
                skipped += 1
                continue
            dr.backward(loss / len(prob.items))
            total += float(loss[0])
            count += 1
        if not fit_gain:
            for c in classes:
                dr.set_grad(prob.opt[f"{c}.g"], 0.0)
        prob.opt.step()
        losses.append(total / max(count, 1))
    fitted = prob.current()
    materials = {
        c: RadioMaterialSpec(
            f"fitted-{c}",
            eps,
            sigma,
            float(np.clip(s, 0, 1)),
            initial[c].xpd_coefficient,
            initial[c].thickness_m,
            f"fitted on {len(usable)} calibration samples",
        )
        for c, (eps, sigma, s, _) in fitted.items()
    }
    summary = {
        "samples": len(usable),
        "skipped_samples": len(samples) - len(usable),
        "evaluations_without_paths": skipped,
        "iterations": int(iterations),
        "seconds": time.perf_counter() - t0,
        "loss_initial_db2": losses[0] if losses else None,
        "loss_final_db2": losses[-1] if losses else None,
    }
    if len(usable) < MIN_CALIBRATION_SAMPLES:
        summary["note"] = (
            f"fewer than {MIN_CALIBRATION_SAMPLES} samples: the fit is weakly identified"
        )
    return MaterialFit(
        classes, materials, {c: v[3] for c, v in fitted.items()}, initial, np.array(losses), summary
    )
