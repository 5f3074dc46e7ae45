"""An independent implementation of the outcome definitions (docs/model.md, "Outcomes", and the
resampling rule of src/metrics/cgm_file.rs), written in plain Python from the text of the
definitions, for plain `minutes,glucose_mg_dl` files. Prints JSON keyed by column name."""
import json
import math
import sys

rows = []
with open(sys.argv[1]) as f:
    next(f)
    for line in f:
        t, g = line.strip().split(",")
        rows.append((float(t), float(g) if g else None))
rows.sort(key=lambda r: r[0])
t0 = rows[0][0]
nbins = int(round((rows[-1][0] - t0) / 5.0)) + 1
bins = [[] for _ in range(nbins)]
for t, g in rows:
    if g is not None:
        bins[int(round((t - t0) / 5.0))].append(g)
series = [sum(b) / len(b) if b else None for b in bins]
vals = [g for g in series if g is not None]
n = len(vals)
mean = sum(vals) / n
sd = math.sqrt(sum((g - mean) ** 2 for g in vals) / (n - 1))

def risk(g):
    f = 1.509 * (math.log(g) ** 1.084 - 5.381)
    return f, 10 * f * f

lbgi = sum(r for f, r in map(risk, vals) if f < 0) / n
hbgi = sum(r for f, r in map(risk, vals) if f > 0) / n
events, in_event, below, above = 0, False, 0, 0
for g in series:
    if g is None:
        below = above = 0
    elif g < 70:
        below, above = below + 1, 0
        if not in_event and below >= 3:
            in_event, events = True, events + 1
    else:
        above, below = above + 1, 0
        if in_event and above >= 3:
            in_event = False
days = n * 5 / 1440
print(json.dumps({
    "pct_below_54": 100 * sum(g < 54 for g in vals) / n,
    "pct_below_70": 100 * sum(g < 70 for g in vals) / n,
    "pct_70_180": 100 * sum(70 <= g <= 180 for g in vals) / n,
    "pct_above_180": 100 * sum(g > 180 for g in vals) / n,
    "pct_above_250": 100 * sum(g > 250 for g in vals) / n,
    "lbgi": lbgi,
    "hbgi": hbgi,
    "mean_mg_dl": mean,
    "sd_mg_dl": sd,
    "cv_pct": 100 * sd / mean,
    "gmi_pct": 3.31 + 0.02392 * mean,
    "low_events_per_day": events / days,
}))
