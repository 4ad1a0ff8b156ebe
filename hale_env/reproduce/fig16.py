"""Fig. 16 (Sec. 5.2.2): the loss function of eq. 26 about the nominal zenith, with the Case 1
and the Case 3 attitude, and the conjugate-gradient iteration of Sec. 3.2 on each.

M = 8.0, triangular scheme, h = 15 km, alpha_A = 1.009, C_i^e = I, no noise, weights
a_l = 1/(N1 + N2 + N3) (A11). The flight status is drawn at random but tilted so that the nominal
zenith in b is (lambda_b0, phi_b0) = (151.22, 85.39) deg, the paper's, i.e. Z_b 4.61 deg from the
zenith. The paper's claim: with the rough Case 1 attitude the loss is non-convex and its minimum
is not at the nominal point; with the Case 3 attitude the iteration converges to it.
"""

from __future__ import annotations

import numpy as np

from .. import rotation as rot
from ..nav.cns import (conjugate_gradient_zenith, loss, loss_grid, solve_attitude, solve_attitude_corrected,
                       zenith_minimising_loss)
from ..sim.star_sensor import StarSensorConfig, StarSensors
from ..units import ARCMIN, ARCSEC, DEG
from .common import Options, format_table, pyplot, save_outputs

H_M = 15_000.0
LAM_B0_DEG, PHI_B0_DEG = 151.22, 85.39
START_OFFSET_DEG = (40.0, -1.5)  # the CG starts here relative to the nominal (lambda_b, phi_b)


GRID_HALF_WIDTH_DEG = 15.0


def _tangent_axes():
    """Unit vectors along increasing lambda_b and phi_b at the nominal zenith."""
    lam0, phi0 = LAM_B0_DEG * DEG, PHI_B0_DEG * DEG
    e_lam = np.array([-np.sin(lam0), np.cos(lam0), 0.0])
    e_phi = np.array([-np.sin(phi0) * np.cos(lam0), -np.sin(phi0) * np.sin(lam0), np.cos(phi0)])
    return rot.unit_from_lonlat(lam0, phi0), e_lam, e_phi


def from_tangent_plane(x, y):
    """Gnomonic projection back to the sphere: tangent-plane offsets (rad) to unit zeta_b."""
    z0, e1, e2 = _tangent_axes()
    v = z0 + np.asarray(x)[..., None] * e1 + np.asarray(y)[..., None] * e2
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def to_tangent_plane(zeta):
    """Unit zeta_b (..., 3) to tangent-plane offsets (deg) at the nominal zenith."""
    z0, e1, e2 = _tangent_axes()
    zeta = np.asarray(zeta, float)
    w = zeta @ z0
    return np.stack([(zeta @ e1) / w, (zeta @ e2) / w], axis=-1) / DEG


def flight_status(seed: int):
    """A random position and heading, with pitch and roll chosen so that zeta_b is the nominal one."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 16]))
    zeta_b = rot.unit_from_lonlat(LAM_B0_DEG * DEG, PHI_B0_DEG * DEG)
    # zeta_b is column 3 of C_n^b = R2(phi_r) R1(theta) R3(-psi): [-sin phi_r cos theta, sin theta, cos phi_r cos theta]
    theta = np.arcsin(zeta_b[1])
    phi_r = np.arctan2(-zeta_b[0], zeta_b[2])
    psi = rng.uniform(0.0, 2.0 * np.pi)
    lon = rng.uniform(0.0, 2.0 * np.pi)
    lat = np.arcsin(rng.uniform(-0.9, 0.9))
    C_n_b = rot.C_n_b_from_euler(psi, theta, phi_r)
    C_i_b = rot.C_i_b_from_relative(C_n_b, 0.0, lat, lon)
    return C_i_b, rot.unit_from_lonlat(lon, lat), zeta_b


def compute(seed: int = 0, grid_n: int = 161) -> dict:
    sensors = StarSensors(StarSensorConfig(noise_arcsec=0.0))
    A, B = sensors.refraction_coefficients(H_M)
    C_true, zeta_i, zeta_b0 = flight_status(seed)
    obs = sensors.observe(C_true, zeta_i, H_M, noise=False)
    attitudes = {
        "case1": solve_attitude(obs.u_r, obs.v_a),
        "case3": solve_attitude_corrected(obs.u_r, obs.v_a, zeta_i, (A, B)).C_i_b,
    }
    lam0, phi0 = LAM_B0_DEG * DEG, PHI_B0_DEG * DEG
    # The nominal zenith is 4.6 deg from the pole of the (lambda_b, phi_b) grid, so the landscape is
    # drawn on the tangent plane at the nominal zenith: x along increasing lambda_b, y along phi_b.
    offsets = np.linspace(-GRID_HALF_WIDTH_DEG, GRID_HALF_WIDTH_DEG, grid_n) * DEG
    X, Y = np.meshgrid(offsets, offsets)
    L, P = rot.lonlat_from_unit(from_tangent_plane(X, Y))
    out = {"seed": seed, "nominal_deg": [LAM_B0_DEG, PHI_B0_DEG], "stars_per_sensor": obs.counts.tolist(),
           "grid_offset_deg": (offsets / DEG).tolist(), "cases": {}}
    start = (lam0 + START_OFFSET_DEG[0] * DEG, phi0 + START_OFFSET_DEG[1] * DEG)
    for name, C in attitudes.items():
        F = loss_grid(C, obs.u_r, obs.v_a, L, P)
        z_min = zenith_minimising_loss(C, obs.u_r, obs.v_a, near=zeta_b0)
        lam_m, phi_m = rot.lonlat_from_unit(z_min)
        cg = conjugate_gradient_zenith(C, obs.u_r, obs.v_a, *start)
        zeta_cg = rot.unit_from_lonlat(cg.lam_b, cg.phi_b)
        err = rot.absolute_from_C_i_b(C)
        true = rot.absolute_from_C_i_b(C_true)
        d_att = np.array(err) - np.array(true)
        d_att[0], d_att[2] = rot.wrap_pi(d_att[0]), rot.wrap_pi(d_att[2])
        out["cases"][name] = {
            "attitude_error_arcsec": (d_att / ARCSEC).tolist(),
            "F_at_nominal": loss(C, zeta_b0, obs.u_r, obs.v_a),
            "F_min": loss(C, z_min, obs.u_r, obs.v_a),
            "minimum_deg": [float(np.mod(lam_m, 2 * np.pi)) / DEG, float(phi_m) / DEG],
            "minimum_tangent_deg": to_tangent_plane(z_min).tolist(),
            "minimum_offset_from_nominal_arcmin": float(np.arccos(np.clip(z_min @ zeta_b0, -1, 1))) / ARCMIN,
            "cg_end_deg": [float(np.mod(rot.lonlat_from_unit(zeta_cg)[0], 2 * np.pi)) / DEG,
                           float(rot.lonlat_from_unit(zeta_cg)[1]) / DEG],
            "cg_end_offset_from_nominal_arcmin": float(np.arctan2(np.linalg.norm(np.cross(zeta_cg, zeta_b0)),
                                                                  zeta_cg @ zeta_b0)) / ARCMIN,
            "cg_iterations": cg.iterations,
            "cg_converged": cg.converged,
            "cg_path_deg": (cg.path / DEG).tolist(),
            "cg_path_tangent_deg": to_tangent_plane(rot.unit_from_lonlat(cg.path[:, 0], cg.path[:, 1])).tolist(),
            "loss_grid": F.tolist(),
        }
    return out


def plot(path, result: dict) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    off = np.array(result["grid_offset_deg"])
    for ax, (name, title) in zip(axes, (("case1", "(a) attitude from Case 1"), ("case3", "(b) attitude from Case 3"))):
        c = result["cases"][name]
        F = np.log10(np.maximum(np.array(c["loss_grid"]), 1e-30))
        cs = ax.contourf(off, off, F, levels=30, cmap="viridis")
        fig.colorbar(cs, ax=ax, label="log10 F")
        ax.plot(0, 0, "r+", ms=14, mew=2, label="nominal zenith")
        ax.plot(*c["minimum_tangent_deg"], "wx", ms=10, mew=2, label="minimum of F")
        p = np.array(c["cg_path_tangent_deg"])
        ax.plot(p[:, 0], p[:, 1], "w.-", lw=0.8, ms=3, label=f"CG path ({c['cg_iterations']} it.)")
        ax.set_xlim(off[0], off[-1])
        ax.set_ylim(off[0], off[-1])
        ax.set_aspect("equal")
        ax.set_xlabel("offset along lambda_b from the nominal zenith (deg of arc)")
        ax.set_ylabel("offset along phi_b (deg)")
        ax.set_title(f"{title}\nminimum of F {c['minimum_offset_from_nominal_arcmin']:.2f}' from the nominal zenith",
                     fontsize=10)
        ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(opts: Options) -> dict:
    result = compute(opts.seed)
    print(f"Fig. 16: loss about the nominal zenith (lambda_b0, phi_b0) = ({LAM_B0_DEG}, {PHI_B0_DEG}) deg, "
          f"M = 8.0, stars per sensor {result['stars_per_sensor']}")
    rows = []
    for name, c in result["cases"].items():
        rows.append([name, float(np.linalg.norm(c["attitude_error_arcsec"])), c["F_at_nominal"], c["F_min"],
                     c["minimum_offset_from_nominal_arcmin"], c["cg_end_offset_from_nominal_arcmin"],
                     c["cg_iterations"], str(c["cg_converged"])])
    print(format_table(["attitude", "att. err \"", "F(nominal)", "F(min)", "min off '", "CG end off '",
                        "CG it.", "converged"], rows))
    print("paper: with Case 1 the loss is non-convex and its minimum is not at the nominal point; with Case 3 "
          "(lambda_b, phi_b) converges to the nominal point")
    slim = {**result, "cases": {k: {kk: vv for kk, vv in v.items() if kk != "loss_grid"}
                                for k, v in result["cases"].items()}}
    save_outputs(slim, "fig16", opts, lambda png: plot(png, result))
    return result
