"""Command-line options that choose and configure a fidelity, shared by every CLI (training, transfer).

    --sim mujoco|lbm
    mujoco: --fluid-model inertia|ellipsoid, --fluid-config FILE.yaml (a calibration), --randomize
    lbm:    --resolution PRESET, --lattice D3Q19|D2Q9, --lbm KEY=VALUE (any `LBMConfig` field, repeatable)

`fidelity_options(args)` turns them into the keyword arguments of `make_physics` (and of the env), only
those given; the fidelity itself checks them when it is built. A run's config.yaml records them with the
LBM's body options pinned (`pin_body`), and `run_env` reads them back.
"""

from __future__ import annotations

import argparse

import yaml

from fidelity import SIMS


def add_fidelity_args(ap: argparse.ArgumentParser, default_sim: str = "mujoco") -> None:
    ap.add_argument("--sim", default=default_sim,
                    help=f"fidelity: {' or '.join(SIMS)} (default {default_sim})")
    ap.add_argument("--fluid-model", choices=("inertia", "ellipsoid"), default=None,
                    help="MuJoCo fluid model (default inertia)")
    ap.add_argument("--fluid-config", default=None, metavar="FILE",
                    help="MuJoCo fluid parameters fitted to the LBM (YAML written by transfer.calibrate)")
    ap.add_argument("--randomize", action="store_true", default=None,
                    help="MuJoCo: per-episode domain randomization of the fluid, inertia, servo and latency")
    ap.add_argument("--resolution", default=None,
                    help="LBM preset: cpu (dx 0.02 m, the default), fine, gpu, refined, refined2, refined3")
    ap.add_argument("--lattice", default=None, help="LBM lattice: D3Q19 (the default) or D2Q9 (2-D section)")
    ap.add_argument("--lbm", action="append", default=None, metavar="KEY=VALUE", type=lbm_option,
                    help="any LBMConfig field, e.g. --lbm nu=1e-4 --lbm window=[0.8,0.8] (repeatable)")


def lbm_option(text: str) -> tuple[str, object]:
    """`KEY=VALUE` -> (key, value parsed as YAML: numbers, lists, strings)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"{text!r} is not KEY=VALUE (e.g. nu=1e-4)")
    try:
        return key.strip(), yaml.safe_load(value)
    except yaml.YAMLError as exc:
        raise argparse.ArgumentTypeError(f"cannot parse the value of {text!r}: {exc}") from exc


def fidelity_options(args: argparse.Namespace) -> dict:
    """The fidelity keyword arguments given on the command line (without `sim`)."""
    names = ("fluid_model", "fluid_config", "randomize", "resolution", "lattice")
    options = {name: getattr(args, name) for name in names if getattr(args, name, None) is not None}
    options.update(dict(getattr(args, "lbm", None) or []))
    return options


def pin_body(env: dict, physics) -> dict:
    """`env` (a run's `sim` and fidelity options) with the body options of the LBM `physics` built from it
    (the keys of `fidelity.lbm.physics.BODY_BEFORE_SHARP`), so that a later default cannot change what the
    run means."""
    if env.get("sim") != "lbm":
        return dict(env)
    cfg = physics.config
    return {**env, "body": cfg.body, "wall": cfg.body_wall, "coupling_intervals": cfg.coupling_intervals}


def run_env(env: dict) -> dict:
    """A run's recorded `env` as the options that rebuild its fidelity: an LBM run recorded before the body
    options were pinned gets the values it ran with."""
    if env.get("sim") != "lbm":
        return dict(env)
    from fidelity.lbm.physics import BODY_BEFORE_SHARP

    return {**BODY_BEFORE_SHARP, **env}
