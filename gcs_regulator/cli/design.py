"""``gcs-regulator design``: the regulator design (K, Π, Γ, L) as text or JSON."""

from __future__ import annotations


from .common import add_design_args, build_design, poles_arg


def add_parser(sub) -> None:
    p = sub.add_parser("design", help="print the regulator design (K, Pi, Gamma, L)")
    add_design_args(p, defaults=True)
    p.add_argument("--vehicle", help="vehicle TOML file with a [vehicle] table")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..theory.disturbance import disturbance_model
    from ..mission.toml_file import load_vehicle_file
    from ..report import format_design, json_text
    from ..theory.vehicle import Vehicle

    vehicle = load_vehicle_file(args.vehicle) if args.vehicle else Vehicle()
    d = build_design(args.plant, args.gain, poles_arg(args), vehicle)
    if args.json:
        out = {k: getattr(d.plant, k).tolist() for k in ("A", "B", "C")}
        out.update({k: getattr(d, k).tolist() for k in ("K", "S", "Q", "Pi", "Gamma", "L")})
        out["eigenvalues"] = [[float(z.real), float(z.imag)] for z in d.eigenvalues]
        out["alpha"] = d.alpha
        out["residuals"] = d.residuals
        out["plant"] = d.plant.name
        out["gain"] = d.gain
        out["inputs"] = list(d.plant.input_names)
        dm = disturbance_model(d)
        out.update(
            Pi_d=dm.Pi_d.tolist(),
            Gamma_d=dm.Gamma_d.tolist(),
            L_d=dm.L_d.tolist(),
            estimator_poles=dm.estimator_poles.tolist(),
        )
        out["residuals"] = {**d.residuals, "disturbance": dm.residual}
        print(json_text(out))
    else:
        print(format_design(d, disturbance_model(d)))
    return 0
