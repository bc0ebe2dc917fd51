"""PNG plots of a log (matplotlib, Agg backend): only what the log contains is plotted.

:func:`collect_series` reads the log into plain arrays (time in seconds from the log start);
:func:`plot_all` draws them. Plots: ``track.png`` (planned path, waypoints and obstacles vs the
flown LOCAL_POSITION_NED track, east right / north up), ``depth.png``, ``attitude.png`` (with the
controller and autopilot references), ``control_error.png``, ``control.png`` (efforts before and
after the limit, disturbance estimate, saturation), ``battery.png`` (voltage, current,
power) and ``thrust.png`` (servo outputs and controller outputs).
"""

from __future__ import annotations

import base64
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companion.errors import LogFileError
from companion.recording.reader import LogReader

_TELEMETRY = ["LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE", "NAV_CONTROLLER_OUTPUT", "SYS_STATUS",
              "BATTERY_STATUS", "SERVO_OUTPUT_RAW", "SCALED_PRESSURE2", "SET_POSITION_TARGET_LOCAL_NED"]


#: the /control/{axis} fields read (the ones a log lacks read NaN: logs from before they existed)
_CONTROL_FIELDS = ("reference", "measurement", "error", "output", "tracked_reference", "disturbance_effort",
                   "raw_output", "saturated")


@dataclass
class Series:
    """Arrays per source: ``msgs[NAME][field]`` (with ``"t"``), ``control[axis][field]``,
    ``planned`` (path_ned, waypoints_ned as (n, 3) arrays) and ``grid`` (occupancy, cell size)."""

    msgs: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    control: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    planned: dict[str, np.ndarray] = field(default_factory=dict)
    grid: tuple[np.ndarray, float] | None = None
    origin: tuple[float, float, float] | None = None
    """Map origin (lat, lon, alt) from the planner record: GLOBAL_POSITION_INT goes on the map with it."""
    start_ns: int = 0
    truth: dict[str, np.ndarray] = field(default_factory=dict)
    """Emulator ground truth (``/truth/state``): t, eta (n, 6), power_w, thrust_n (n, k), battery V/A."""


def _num(v: Any) -> float:
    return float("nan") if v is None or isinstance(v, (str, list, dict)) else float(v)


def collect_series(log: LogReader) -> Series:
    """Read the telemetry, controller and planner channels of ``log`` into arrays."""
    s = Series(start_ns=log.start_ns)
    t0 = log.start_ns
    rows: dict[str, list[dict[str, Any]]] = {}
    times: dict[str, list[float]] = {}
    for t, name, d in log.mavlink_messages(_TELEMETRY):
        direction = d.get("_meta", {}).get("direction")
        # telemetry as received; setpoints as the companion sent them
        if (name == "SET_POSITION_TARGET_LOCAL_NED") != (direction == "out"):
            continue
        rows.setdefault(name, []).append(d)
        times.setdefault(name, []).append((t - t0) / 1e9)
    for name, items in rows.items():
        keys = [k for k, v in items[0].items() if not k.startswith("_") and not isinstance(v, (str, dict))]
        arrays = {"t": np.asarray(times[name])}
        for k in keys:
            if isinstance(items[0][k], list):
                arrays[k] = np.asarray([[_num(x) for x in d.get(k) or []] for d in items], dtype=float)
            else:
                arrays[k] = np.asarray([_num(d.get(k)) for d in items])
        s.msgs[name] = arrays
    control_topics = [t for t in log.channels() if t.startswith("/control/")]
    ctl: dict[str, dict[str, list[float]]] = {}
    for m in log.iter_messages(control_topics):
        d = m.json()
        c = ctl.setdefault(m.topic[len("/control/"):], {"t": [], **{k: [] for k in _CONTROL_FIELDS}})
        c["t"].append((m.log_time_ns - t0) / 1e9)
        for k in _CONTROL_FIELDS:
            c[k].append(_num(d.get(k)))
    s.control = {axis: {k: np.asarray(v) for k, v in c.items()} for axis, c in ctl.items()}
    for m in log.iter_messages(["/planner/result"]):
        d = m.json()
        s.planned = {k: np.asarray([[_num(p.get("north_m")), _num(p.get("east_m")), _num(p.get("down_m"))]
                                    for p in d.get(k) or []], dtype=float).reshape(-1, 3)
                     for k in ("path_ned", "waypoints_ned")}
        o = d.get("origin")
        if o:
            s.origin = (float(o["lat_deg"]), float(o["lon_deg"]), float(o.get("alt_m") or 0.0))
    states = [(m.log_time_ns, m.json()) for m in log.iter_messages(["/truth/state"])]
    if states:
        s.truth = {
            "t": np.asarray([(t - t0) / 1e9 for t, _ in states]),
            "eta": np.asarray([[_num(x) for x in d["eta"]] for _, d in states]),
            "power_w": np.asarray([_num(d.get("power_w")) for _, d in states]),
            "thrust_n": np.asarray([[_num(x) for x in d.get("thrust_n") or []] for _, d in states], dtype=float),
            "voltage_v": np.asarray([_num((d.get("battery") or {}).get("voltage_v")) for _, d in states]),
            "current_a": np.asarray([_num((d.get("battery") or {}).get("current_a")) for _, d in states]),
        }
    for m in log.iter_messages(["/planner/grid"]):
        d = m.json()
        cols = int(d["column_count"])
        data = np.frombuffer(base64.b64decode(d["data"]), np.uint8)
        if cols > 0 and data.size % cols == 0:
            s.grid = (data.reshape(-1, cols), float(d["cell_size"]["x"]))
    return s


def _flown_track(s: Series) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(north, east, source): GLOBAL_POSITION_INT in the map frame when the map origin is known
    (LOCAL_POSITION_NED is relative to the autopilot's EKF origin, not the map corner)."""
    gpi = s.msgs.get("GLOBAL_POSITION_INT")
    if gpi is not None and s.origin is not None:
        from companion.planning.geo import GeoOrigin, geodetic_to_ned

        lat, lon, alt = s.origin
        ok = (gpi["lat"] != 0) | (gpi["lon"] != 0)
        if np.any(ok):
            n, e, _ = geodetic_to_ned(gpi["lat"][ok] * 1e-7, gpi["lon"][ok] * 1e-7, np.full(int(ok.sum()), alt),
                                      GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=alt))
            return np.atleast_1d(n), np.atleast_1d(e), "GLOBAL_POSITION_INT on the map"
    lpn = s.msgs.get("LOCAL_POSITION_NED")
    if lpn is not None:
        return lpn["x"], lpn["y"], "LOCAL_POSITION_NED, EKF origin"
    return None


def merge_truth(s: Series, truth: Series) -> Series:
    """``s`` with the ground truth of an emulator log, on the same (wall-clock) time axis."""
    if truth.truth:
        shifted = dict(truth.truth)
        shifted["t"] = truth.truth["t"] + (truth.start_ns - s.start_ns) / 1e9
        s.truth = shifted
    return s


def _track_figure(plt, s: Series):
    """Top view in map metres (east right, north up, equal axes fitted to the map): obstacles
    black, inflation margin grey, the planned waypoint line (what the vehicle is asked to fly) over
    the planner's cell path, the flown and the true track; the legend sits outside the map."""
    from matplotlib.colors import ListedColormap

    extent = None
    if s.grid is not None:
        cells, size = s.grid  # data row 0 = southern row, columns east; 0 free, 50 margin, 100 obstacle
        extent = (0.0, cells.shape[1] * size, 0.0, cells.shape[0] * size)
    width, height = (extent[1], extent[3]) if extent else (1.0, 1.0)
    map_w = 7.0 if width >= height else max(3.0, 7.0 * width / height)
    fig, ax = plt.subplots(figsize=(map_w + 3.2, max(2.5, map_w * height / width) + 0.9))
    if extent is not None:
        layer = np.where(cells >= 100, 2, np.where(cells >= 50, 1, 0))
        ax.imshow(layer, origin="lower", cmap=ListedColormap(["#ffffff", "#c8c8c8", "#202020"]), vmin=0, vmax=2,
                  interpolation="nearest", extent=extent)
        ax.plot([], [], "s", color="#202020", label="obstacle")
        if np.any(layer == 1):
            ax.plot([], [], "s", color="#c8c8c8", label="inflation margin")
    path = s.planned.get("path_ned")
    if path is not None and len(path):
        ax.plot(path[:, 1], path[:, 0], ":", color="tab:blue", lw=1.2, label="planned cell path")
    wps = s.planned.get("waypoints_ned")
    if wps is not None and len(wps):
        ax.plot(wps[:, 1], wps[:, 0], "-o", color="tab:orange", lw=1.6, ms=4, label="planned waypoint line")
    flown = _flown_track(s)
    if flown is not None:
        north, east, label = flown
        ax.plot(east, north, "-", color="tab:red", lw=1.2, label=f"flown ({label})")
        ax.plot(east[:1], north[:1], "g^", ms=9, label="start")
    if s.truth:
        ax.plot(s.truth["eta"][:, 1], s.truth["eta"][:, 0], "--", color="tab:green", lw=1.0,
                label="true track (emulator)")
    ax.set_aspect("equal")
    if extent is not None:
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("Track: planned vs flown")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    return fig


#: Controller axes whose state is an angle (radians in ``/control/{axis}``; plotted in degrees).
ANGLE_AXES = ("roll", "pitch", "yaw")


def control_error_figure(plt, s: Series):
    """Reference minus measurement per controller axis: lengths (depth, metres) and angles
    (degrees) on panels of their own, so no axis mixes units."""
    groups = [("error (m)", [a for a in sorted(s.control) if a not in ANGLE_AXES], 1.0),
              ("error (deg)", [a for a in ANGLE_AXES if a in s.control], float(np.degrees(1.0)))]
    groups = [g for g in groups if g[1]]
    fig, axes = plt.subplots(len(groups), 1, figsize=(9, 2.4 + 2.2 * len(groups)), sharex=True, squeeze=False)
    for ax, (label, names, scale) in zip(axes[:, 0], groups):
        for axis in names:
            c = s.control[axis]
            ax.plot(c["t"], c["error"] * scale, label=axis)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_ylabel(label)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].set_title("Controller error per axis (reference - measurement)")
    return fig


def _control_efforts_figure(plt, s: Series, save) -> None:
    """``control.png``: per axis, the effort before and after the controller's limit, the share
    spent against the estimated disturbance (-z3 / b0) and the saturated steps."""
    axes_ = sorted(s.control)
    fig, axs = plt.subplots(len(axes_), 1, figsize=(9, 2.2 * len(axes_) + 0.6), sharex=True, squeeze=False)
    for ax, axis in zip(axs[:, 0], axes_):
        c = s.control[axis]
        ax.plot(c["t"], c["raw_output"], lw=0.8, label="effort before limit")
        ax.plot(c["t"], c["output"], lw=0.8, label="effort sent")
        if np.any(np.isfinite(c["disturbance_effort"])):
            ax.plot(c["t"], c["disturbance_effort"], lw=0.8, label="against the disturbance (-z3/b0)")
        sat = np.nan_to_num(c["saturated"]) > 0.5
        if sat.any():
            ax.plot(c["t"][sat], c["output"][sat], "r.", ms=2, label="saturated")
        ax.set_ylabel(f"{axis} effort")
        ax.legend(fontsize=7, loc="upper right")
    axs[-1, 0].set_xlabel("time (s)")
    axs[0, 0].set_title("Controller efforts and disturbance estimates")
    save(fig, "control.png")


def plot_all(s: Series, out_dir: Path) -> list[Path]:
    """Write every plot the data allows into ``out_dir``; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogFileError(f"{out_dir}: cannot create folder ({exc.strerror or exc})") from None
    written: list[Path] = []

    def save(fig, name: str) -> None:
        path = out_dir / name
        fig.tight_layout()
        fig.savefig(path, dpi=110, bbox_inches="tight")  # keeps a legend outside the axes in the picture
        plt.close(fig)
        written.append(path)

    lpn = s.msgs.get("LOCAL_POSITION_NED")
    has_path = len(s.planned.get("path_ned", ())) > 0
    truth = s.truth or None
    if has_path or lpn is not None or s.grid is not None or truth is not None:
        save(_track_figure(plt, s), "track.png")

    gpi = s.msgs.get("GLOBAL_POSITION_INT")
    spt = s.msgs.get("SET_POSITION_TARGET_LOCAL_NED")
    depth_ctl = s.control.get("depth")
    if lpn is not None or gpi is not None or depth_ctl is not None or truth is not None:
        fig, ax = plt.subplots(figsize=(9, 4))
        if truth is not None:
            ax.plot(truth["t"], truth["eta"][:, 2], color="tab:green", lw=1.0, label="true depth (emulator)")
        if lpn is not None:
            ax.plot(lpn["t"], lpn["z"], label="depth (LOCAL_POSITION_NED z)")
        if gpi is not None:
            ax.plot(gpi["t"], -gpi["relative_alt"] / 1000.0, "--", label="depth (-relative_alt)")
        if spt is not None:
            ax.step(spt["t"], spt["z"], where="post", label="setpoint z (SET_POSITION_TARGET)")
        if depth_ctl is not None:
            ax.plot(depth_ctl["t"], depth_ctl["reference"], ":", label="depth reference (companion)")
        ax.invert_yaxis()
        ax.set_xlabel("time (s)")
        ax.set_ylabel("depth (m, down)")
        ax.set_title("Depth")
        ax.legend(fontsize=8)
        save(fig, "depth.png")

    att = s.msgs.get("ATTITUDE")
    nav = s.msgs.get("NAV_CONTROLLER_OUTPUT")
    if att is not None or truth is not None:
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for i, (ax, key, nav_key) in enumerate(zip(axes, ("roll", "pitch", "yaw"), ("nav_roll", "nav_pitch", "nav_bearing"))):
            if att is not None:
                ax.plot(att["t"], np.degrees(att[key]), label=key)
            if truth is not None:
                ax.plot(truth["t"], np.degrees(truth["eta"][:, 3 + i]), color="tab:green", lw=0.8, label=f"true {key}")
            if nav is not None:
                ref = nav[nav_key]
                if key == "yaw":
                    ref = (ref + 180.0) % 360.0 - 180.0
                ax.plot(nav["t"], ref, "--", label=f"{nav_key} (autopilot)")
            ctl = s.control.get(key)
            if ctl is not None:
                ax.plot(ctl["t"], np.degrees(ctl["reference"]), ":", label=f"{key} reference (companion)")
            ax.set_ylabel(f"{key} (deg)")
            ax.legend(fontsize=7, loc="upper right")
        axes[-1].set_xlabel("time (s)")
        axes[0].set_title("Attitude with references")
        save(fig, "attitude.png")

    if s.control:
        save(control_error_figure(plt, s), "control_error.png")
        _control_efforts_figure(plt, s, save)

    sys_status = s.msgs.get("SYS_STATUS")
    batt = s.msgs.get("BATTERY_STATUS")
    if sys_status is not None or batt is not None or truth is not None:
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        volts = amps = tv = None
        if truth is not None:
            axes[0].plot(truth["t"], truth["voltage_v"], color="tab:green", lw=0.8, label="true (emulator)")
            axes[1].plot(truth["t"], truth["current_a"], color="tab:green", lw=0.8, label="true (emulator)")
            axes[2].plot(truth["t"], truth["power_w"], color="tab:green", lw=0.8, label="true electrical power")
        if sys_status is not None:
            tv = sys_status["t"]
            volts = sys_status["voltage_battery"] / 1000.0
            amps = np.where(sys_status["current_battery"] < 0, np.nan, sys_status["current_battery"] / 100.0)
        if batt is not None and (amps is None or np.all(np.isnan(amps))):
            tv = batt["t"]
            amps = np.where(batt["current_battery"] < 0, np.nan, batt["current_battery"] / 100.0)
            cells = batt["voltages"]
            valid = np.where(cells >= 65535, 0, cells)
            volts = valid.sum(axis=1) / 1000.0 if volts is None or len(volts) != len(tv) else volts
        if tv is not None:
            axes[0].plot(tv, volts, label="reported")
            axes[1].plot(tv, amps, label="reported")
            axes[2].plot(tv, volts * amps, label="reported V x A")
        axes[0].set_ylabel("voltage (V)")
        axes[1].set_ylabel("current (A)")
        axes[2].set_ylabel("power (W)")
        for ax in axes:
            ax.legend(fontsize=7)
        axes[2].set_xlabel("time (s)")
        axes[0].set_title("Battery and power")
        save(fig, "battery.png")

    servo = s.msgs.get("SERVO_OUTPUT_RAW")
    outputs = {a: c for a, c in s.control.items() if np.any(np.isfinite(c["output"]))}
    true_thrust = truth["thrust_n"] if truth is not None and truth["thrust_n"].size else None
    if servo is not None or outputs or true_thrust is not None:
        rows = (servo is not None) + bool(outputs) + (true_thrust is not None)
        fig, axes = plt.subplots(rows, 1, figsize=(9, 3 * rows + 1), squeeze=False, sharex=True)
        row = 0
        if true_thrust is not None:
            ax = axes[row][0]
            for i in range(true_thrust.shape[1]):
                ax.plot(truth["t"], true_thrust[:, i], lw=0.8, label=f"thruster {i + 1}")
            ax.set_ylabel("thrust (N, emulator)")
            ax.set_title("Thrust")
            ax.legend(fontsize=7, ncol=4)
            row += 1
        if servo is not None:
            ax = axes[row][0]
            for i in range(1, 9):
                key = f"servo{i}_raw"
                if key in servo and np.any(servo[key] > 0):
                    ax.plot(servo["t"], servo[key], lw=0.8, label=f"motor {i}")
            ax.axhline(1500, color="k", lw=0.5)
            ax.set_ylabel("PWM (us), 1500 = no thrust")
            ax.set_title("Thrust: thruster outputs")
            ax.legend(fontsize=7, ncol=4)
            row += 1
        if outputs:
            ax = axes[row][0]
            for axis, c in sorted(outputs.items()):
                ax.plot(c["t"], c["output"], label=axis)
            ax.set_ylabel("controller output")
            ax.legend(fontsize=8)
        axes[-1][0].set_xlabel("time (s)")
        save(fig, "thrust.png")
    return written

