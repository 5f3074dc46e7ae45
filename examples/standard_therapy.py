#!/usr/bin/env python3
"""Standard pump therapy as an external controller of `trial` (protocol 1, described in
docs/external_controllers.md): the programmed basal rate, plus carbohydrate / ICR for each
announced meal and, with --correction, a correction (CGM - 120) / CF at meal time.

It does what the built-in `controller = "standard_therapy"` arm does, operation for
operation, so the two give the same tables (tests/suite/external_controller.rs checks it). Use it as
the skeleton of your own controller: read a line, answer a line, flush.
"""

import json
import sys

PERIOD_MIN = 5
CORRECTION_TARGET_MG_DL = 120.0


def main() -> None:
    correction = "--correction" in sys.argv[1:]
    patient = None
    for line in sys.stdin:
        message = json.loads(line)
        if message["type"] == "reset":
            if message["protocol"] != 1:
                sys.exit(f"protocol {message['protocol']} is not 1")
            patient = message["patient"]
            continue
        basal = patient["basal_u_per_h"] * PERIOD_MIN / 60.0
        meals = message["announced"]
        bolus = sum(m["carbs_g"] for m in meals) / patient["icr_g_per_u"]
        if correction and meals:
            excess = message["cgm_mg_dl"] - CORRECTION_TARGET_MG_DL
            bolus += max(excess / patient["cf_mg_dl_per_u"], 0.0)
        print(json.dumps({"insulin_u": basal + bolus, "pramlintide_mcg": 0.0}), flush=True)


if __name__ == "__main__":
    main()
