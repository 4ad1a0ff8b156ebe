"""The IMU presets seen as a navigation engineer sees a data sheet: the Allan deviation of each
preset's static record (the output minus the truth of a static, level IMU, made by the flight's
own IMU kernel, :func:`hale_env.sim.imu.static_record`), computed by allantools, beside the
closed form of the configured white noise, Gauss-Markov instability and random walk.

Not a figure of the paper; the check that what the navigator sees is what each preset's YAML
says (``--imu NAME`` for one preset, every preset by default; ``--runs`` the record length in
hours, default 55).
"""

from __future__ import annotations

import numpy as np
from tqdm.auto import tqdm

from ..sim.imu import allan_variance_model, imu_preset_names, load_imu_preset, static_record
from ..units import DEG_PER_HOUR, MICRO_G
from .common import Options, format_table, output_name, pyplot, save_outputs

TAUS = np.array([0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0])
UNITS = {"gyro": (DEG_PER_HOUR, "deg/h"), "accel": (MICRO_G, "ug")}


def allan(preset: str, hours: float, seed: int) -> dict:
    """Simulated (the three axes' Allan variances averaged) and closed-form Allan deviations of
    one preset, in deg/h and ug, at :data:`TAUS` up to a tenth of the record."""
    import allantools

    cfg = load_imu_preset(preset)
    rec = static_record(cfg, hours * 3600.0, seed=seed)
    taus = TAUS[TAUS <= hours * 360.0]
    out = {"preset": preset, "record_h": hours, "taus_s": taus.tolist()}
    for sensor, (unit, name) in UNITS.items():
        data = rec[f"{sensor}_error"]
        avar = [allantools.oadev(data[:, a], rate=cfg.rate_hz, data_type="freq", taus=taus)[1] ** 2 for a in range(3)]
        sim = np.sqrt(np.mean(avar, axis=0)) / unit
        closed = np.sqrt(allan_variance_model(cfg, taus, sensor)) / unit
        out[sensor] = {"unit": name, "simulated": sim.tolist(), "closed_form": closed.tolist(),
                       "ratio": (sim / np.where(closed > 0, closed, np.nan)).tolist()}
    return out


def plot(path, results: list[dict]) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    for k, r in enumerate(results):
        for ax, sensor in zip(axes, UNITS):
            d = r[sensor]
            ax.loglog(r["taus_s"], d["closed_form"], color=f"C{k}", lw=1.2, label=f"{r['preset']} (closed form)")
            ax.loglog(r["taus_s"], d["simulated"], "o", color=f"C{k}", ms=4, label=f"{r['preset']} (simulated)")
    for ax, sensor in zip(axes, UNITS):
        ax.set_xlabel("averaging time tau (s)")
        ax.set_ylabel(f"Allan deviation ({UNITS[sensor][1]})")
        ax.set_title(f"{'gyro' if sensor == 'gyro' else 'accelerometer'}: simulated (allantools) and closed form")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(opts: Options) -> dict:
    presets = [opts.imu] if opts.extra.get("imu_given") else imu_preset_names()
    hours = float(opts.runs or 55)
    results = []
    for preset in tqdm(presets, disable=not opts.progress, desc="Allan deviation per preset", leave=False):
        results.append(allan(preset, hours, opts.seed))
    for r in results:
        rows = []
        for j, tau in enumerate(r["taus_s"]):
            rows.append([tau, r["gyro"]["simulated"][j], r["gyro"]["closed_form"][j],
                         r["accel"]["simulated"][j], r["accel"]["closed_form"][j]])
        print(f"Allan deviation of the {r['preset']} IMU ({r['record_h']:.0f} h static record, 3 axes)")
        print(format_table(["tau s", "gyro deg/h", "closed form", "accel ug", "closed form"], rows))
        worst = max(abs(x - 1) for s in UNITS for x in r[s]["ratio"] if x == x)
        print(f"largest departure from the closed form: {100 * worst:.1f} %\n")
    result = {"presets": results}
    name = output_name("allan", opts) if opts.extra.get("imu_given") else "allan"
    save_outputs(result, name, opts, lambda png: plot(png, results))
    return result
