"""Insertion trace as a hand-written SVG, the paper's figures: the TCP's x, y, z (mm, relative to
the start, world frame), and the wrist's force and torque as the sensor reads them (N, N·m),
against time, with the controller's phases shaded. No plotting library needed."""

from xml.sax.saxutils import escape

PHASE_COLOURS = {
    "linear": "#dbe9f6",
    "spiral": "#fde8c8",
    "impedance": "#d9f2d9",
    "retract": "#f4d6d6",
}
SERIES = [("x", "#1f77b4"), ("y", "#ff7f0e"), ("z", "#2ca02c")]
FORCE_SERIES = [("Fx", "#1f77b4"), ("Fy", "#ff7f0e"), ("Fz", "#2ca02c")]
TORQUE_SERIES = [("Mx", "#1f77b4"), ("My", "#ff7f0e"), ("Mz", "#2ca02c")]


def _phase_spans(samples):
    spans, start, phase = [], None, None
    for s in samples:
        if s["phase"] != phase:
            if phase is not None:
                spans.append((phase, start, s["t"]))
            phase, start = s["phase"], s["t"]
    if phase is not None:
        spans.append((phase, start, samples[-1]["t"]))
    return spans


def _panel(out, x0, y0, w, h, times, series, ylabel, spans):
    t0, t1 = times[0], times[-1]
    values = [v for _, _, vs in series for v in vs]
    lo, hi = (min(values), max(values)) if values else (0.0, 1.0)
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    pad = 0.05 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    dt = (t1 - t0) or 1.0

    def px(t):
        return x0 + (t - t0) / dt * w

    def py(v):
        return y0 + h - (v - lo) / (hi - lo) * h

    for phase, a, b in spans:
        colour = PHASE_COLOURS.get(phase)
        if colour:
            out.append('<rect x="%.2f" y="%.2f" width="%.2f" height="%.2f" fill="%s"/>'
                       % (px(a), y0, max(0.5, px(b) - px(a)), h, colour))
    out.append('<rect x="%d" y="%d" width="%d" height="%d" fill="none" stroke="#444"/>' % (x0, y0, w, h))
    for k in range(6):  # time ticks along the bottom
        t = t0 + k / 5.0 * dt
        out.append('<line x1="%.2f" y1="%d" x2="%.2f" y2="%d" stroke="#444"/>' % (px(t), y0 + h, px(t), y0 + h + 4))
        out.append('<text x="%.2f" y="%d" font-size="10" text-anchor="middle">%.3g</text>' % (px(t), y0 + h + 14, t - t0))
    for frac in (0.0, 0.5, 1.0):
        v = lo + frac * (hi - lo)
        out.append('<text x="%d" y="%.1f" font-size="10" text-anchor="end">%.3g</text>' % (x0 - 4, py(v) + 3, v))
    out.append('<text x="%d" y="%d" font-size="11" transform="rotate(-90 %d %d)" text-anchor="middle">%s</text>'
               % (x0 - 42, y0 + h // 2, x0 - 42, y0 + h // 2, escape(ylabel)))
    for name, colour, vs in series:
        pts = " ".join("%.2f,%.2f" % (px(t), py(v)) for t, v in zip(times, vs))
        out.append('<polyline fill="none" stroke="%s" stroke-width="1.2" points="%s"/>' % (colour, pts))
    lx = x0 + 8
    for name, colour, _ in series:
        out.append('<text x="%d" y="%d" font-size="11" fill="%s">%s</text>' % (lx, y0 + 14, colour, escape(name)))
        lx += 12 + 7 * len(name)


def trace_svg(samples, title="insertion trace", width=900, height=800):
    """SVG text for a list of trace samples as returned by job.trace (each with t, phase, p and
    wrench: the sensor's [Fx, Fy, Fz, Mx, My, Mz])."""
    out = ['<svg xmlns="http://www.w3.org/2000/svg" width="%d" height="%d" font-family="sans-serif">'
           % (width, height), '<rect width="100%" height="100%" fill="white"/>',
           '<text x="%d" y="20" font-size="14" text-anchor="middle">%s</text>' % (width // 2, escape(title))]
    if not samples:
        out.append('<text x="%d" y="%d" text-anchor="middle">no samples</text>' % (width // 2, height // 2))
        out.append("</svg>")
        return "\n".join(out)
    times = [s["t"] for s in samples]
    t0, t1 = times[0], times[-1]
    p0 = samples[0]["p"]
    pos = [(name, colour, [(s["p"][i] - p0[i]) * 1000.0 for s in samples]) for i, (name, colour) in enumerate(SERIES)]
    force = [(name, colour, [s["wrench"][i] for s in samples]) for i, (name, colour) in enumerate(FORCE_SERIES)]
    torque = [(name, colour, [s["wrench"][3 + i] for s in samples]) for i, (name, colour) in enumerate(TORQUE_SERIES)]
    spans = _phase_spans(samples)
    x0, w, h, gap = 70, width - 100, 200, 34
    _panel(out, x0, 40, w, h, times, pos, "position − start (mm)", spans)
    _panel(out, x0, 40 + h + gap, w, h, times, force, "force, sensor (N)", spans)
    _panel(out, x0, 40 + 2 * (h + gap), w, h, times, torque, "torque, sensor (N·m)", spans)
    y_axis = 40 + 3 * h + 2 * gap + 32
    out.append('<text x="%d" y="%d" font-size="11" text-anchor="middle">time since the start (s); the trace'
               ' runs %.3f … %.3f s of the backend clock</text>' % (x0 + w // 2, y_axis + 4, t0, t1))
    lx = x0
    for phase, colour in PHASE_COLOURS.items():
        out.append('<rect x="%d" y="%d" width="12" height="12" fill="%s" stroke="#888"/>'
                   % (lx, y_axis + 12, colour))
        out.append('<text x="%d" y="%d" font-size="11">%s</text>' % (lx + 16, y_axis + 22, phase))
        lx += 100
    out.append("</svg>")
    return "\n".join(out)


def samples_from_csv(path):
    """Trace samples from the CSV that the controller writes (compliance::writeTraceCsv, e.g. from
    `twinsert-trials --trace-csv`), in the shape job.trace returns."""
    import csv

    samples = []
    with open(path, newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            samples.append({
                "t": float(row["t"]),
                "phase": row["phase"],
                "p": [float(row["p_x"]), float(row["p_y"]), float(row["p_z"])],
                "force_world": [float(row["force_world_x"]), float(row["force_world_y"]), float(row["force_world_z"])],
                "wrench": [float(row["wrench_" + k]) for k in ("fx", "fy", "fz", "mx", "my", "mz")],
            })
    return samples


def main(argv=None):
    """python3 -m twinsert.plot TRACE.csv OUT.svg [TITLE]"""
    import sys

    args = sys.argv[1:] if argv is None else argv
    if len(args) not in (2, 3):
        print("usage: python3 -m twinsert.plot TRACE.csv OUT.svg [TITLE]", file=sys.stderr)
        return 2
    samples = samples_from_csv(args[0])
    with open(args[1], "w", encoding="utf-8") as out:
        out.write(trace_svg(samples, title=args[2] if len(args) == 3 else args[0]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
