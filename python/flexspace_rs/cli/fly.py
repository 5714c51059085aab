"""``flexspace fly``: Monte Carlo flights of a plan file on nonlinear models
drawn from an uncertainty set, open loop or with the tracking controller."""

from __future__ import annotations

import argparse
import os

from .common import EXIT_OK, add_output_options, publish, say, staging

_FLY_EPILOG = """\
examples:
  flexspace fly plan-out/plan.json --samples 200 --seed 7                open loop
  flexspace fly plan-out/plan.json --samples 200 --seed 7 --feedback lqr with the tracking controller

Each model is drawn from an uncertainty set and flown on the nonlinear
model (1) from the planned state at the start of pre-actuation. A robust
plan's file carries the set it was planned for: without any of the set's
options (--EI ... --truth-modes) it is flown on that set, with its own feedback (lqr), and
against its design bounds. Otherwise the set is the options', whose defaults
are issue 15's: EI and tip masses +-10%, zeta in [0, 0.02], 3 modes per link.
--feedback lqr adds the time-varying LQR about the plan (full-state
measurement of the planning model's coordinates). Writes
DIR/flights.json (every model's peaks / bounds and tip error) and
DIR/flights.png. exit codes: 0 flown (violations are results), 2 bad input,
1 internal error.
"""


#: The uncertainty set `flexspace fly` draws from when the plan has none of its own (issue 15's).
FLY_SET_DEFAULTS = {"EI": 0.1, "density": 0.0, "tip_mass": 0.1, "hub_inertia": 0.0, "zeta": (0.0, 0.02), "truth_modes": 3}


def add_parser(sub) -> None:  # noqa: ANN001
    fl = sub.add_parser("fly", help="fly a plan file on sampled nonlinear models (Monte Carlo), open or closed loop",
                        description="Monte Carlo flights of a plan on models drawn from an uncertainty set.",
                        epilog=_FLY_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    fl.add_argument("plan", metavar="PLAN.json", help="a plan file written by `flexspace plan`")
    fl.add_argument("--samples", type=int, default=50, metavar="N", help="models to fly (default: 50)")
    fl.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the sample (default: 0)")
    fl.add_argument("--feedback", choices=("none", "lqr"), default=None,
                    help="none (u* open loop; the default) or lqr (a robust plan's default)")
    # The set's options default to None: "not given", so that a robust plan's own set is used.
    fl.add_argument("--EI", type=float, default=None, metavar="R", help="relative range of link EI (default: 0.1)")
    fl.add_argument("--density", type=float, default=None, metavar="R", help="relative range of link density (default: 0)")
    fl.add_argument("--tip-mass", type=float, default=None, metavar="R", help="relative range of tip masses (default: 0.1)")
    fl.add_argument("--hub-inertia", type=float, default=None, metavar="R", help="relative range of hub inertias (default: 0)")
    fl.add_argument("--zeta", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                    help="range of the damping ratio (default: 0 0.02)")
    fl.add_argument("--truth-modes", type=int, default=None, metavar="N", help="modes per link of the models (default: 3)")
    add_output_options(fl, "fly-out", figures="skip the figure")


def cmd_fly(args) -> int:  # noqa: ANN001
    import json

    from ..errors import InvalidParameterError
    from ..flights import design_scenario, fly
    from ..io import load_plan
    from ..scenario import write_text_atomic
    from ..tracking import tracking_controller
    from ..uncertainty import Uncertainty

    if args.samples < 1:
        raise InvalidParameterError(f"--samples must be at least 1, got {args.samples}")
    plan = load_plan(args.plan)
    given = {"EI": args.EI, "density": args.density, "tip_mass": args.tip_mass, "hub_inertia": args.hub_inertia,
             "zeta": None if args.zeta is None else tuple(args.zeta), "truth_modes": args.truth_modes}
    own = design_scenario(plan).uncertainty  # a robust plan's own set
    if own is not None and all(v is None for v in given.values()):
        unc = own
        say(f"flexspace: the plan carries its uncertainty set: flying on it ({own.describe()})", args.quiet)
        if args.feedback is None:
            args.feedback = "lqr"
            say("flexspace: with the plan's own feedback (--feedback lqr; --feedback none for open loop)", args.quiet)
    else:
        unc = Uncertainty(**{k: FLY_SET_DEFAULTS[k] if v is None else v for k, v in given.items()})
    robots = unc.sample(args.samples, args.seed, plan.scenario.robot)
    with staging(args) as (out, stage):
        law = None
        if args.feedback == "lqr":
            say("flexspace: the tracking controller's Riccati sweep ...", args.quiet)
            law = tracking_controller(plan)
        say(f"flexspace: flying {args.samples} models ({unc.describe()}) ...", args.quiet)
        flights = fly(plan, robots, law)
        print(f"tf* = {plan.tf:.4f} s; {flights.verdict()}")
        doc = {"plan": os.path.abspath(args.plan), "tf": plan.tf, "seed": args.seed, "uncertainty": unc.to_dict(),
               "uncertainty_from": "plan" if unc is own else "options",
               **flights.to_dict()}

        def write() -> None:
            write_text_atomic(os.path.join(stage, "flights.json"), json.dumps(doc, indent=1) + "\n")
            if not args.no_figures:
                from ..report.flights import flights_figure

                flights_figure(plan, flights, law, os.path.join(stage, "flights.png"))

        publish(write, stage, out, "fly")
    say(f"flexspace: wrote {args.out}", args.quiet)
    return EXIT_OK
