"""Numerical conditioning of the aeroelastic system's true NARMAX model versus sampling rate.

The paper gives no sampling rate for its simulation.  This benchmark tabulates, for
fs ∈ {10, 20, 50, 100, 200} Hz (paper preset: 0.3·u + tanh u, ZOH, feedthrough dropped, uniform input
of variance 8):

* samples per period of the two ~2 Hz modes;
* the largest modulus of the AR polynomial's roots and their smallest distance to z = 1;
* ‖b‖/‖a‖, the size of the input coefficients relative to the AR coefficients;
* the 2-norm condition number of the regressor matrix of the 16 true terms (raw and with unit-norm
  columns);
* the smallest noncentrality |θ|/se(θ̂) (expected |t|) of a true term in a least-squares fit with the
  noise known — an optimistic detectability proxy.  It grows like √N.

Detection rate versus fs needs structure detection and is not part of this benchmark (a
``detectability_table`` will be added alongside it).

Run::

    .venv/bin/python benchmarks/bench_sampling_rate.py [--n 20000] [--snr-db 10] [--seed 0]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

import numpy as np

from narmax.systems import AeroelasticSystem

FS_VALUES = (10.0, 20.0, 50.0, 100.0, 200.0)


def conditioning_table(
    fs_values: Sequence[float] = FS_VALUES, n: int = 20000, snr_db: float = 10.0, seed: int = 0
) -> list[dict[str, object]]:
    """Conditioning metrics of the paper preset at each sampling rate.

    Parameters
    ----------
    fs_values : sequence of float
        Sampling rates in Hz.
    n : int, default 20000
        Record length for the regressor matrix.
    snr_db : float, default 10.0
        Output SNR.
    seed : int, default 0
        Seed of the realisation.

    Returns
    -------
    list of dict
        One :meth:`narmax.systems.AeroelasticSystem.conditioning` dict per rate.
    """
    return [
        AeroelasticSystem.paper(fs=float(fs)).conditioning(n=n, snr_db=snr_db, seed=seed) for fs in fs_values
    ]


def format_table(rows: list[dict[str, object]]) -> str:
    """Render the conditioning rows as a fixed-width text table.

    Parameters
    ----------
    rows : list of dict
        Output of :func:`conditioning_table`.

    Returns
    -------
    str
        The table.
    """
    header = (
        f"{'fs [Hz]':>8} {'samples/period':>15} {'max|root|':>10} {'min|1-root|':>12} {'|b|/|a|':>8} "
        f"{'cond(Psi)':>10} {'cond(norm)':>10} {'min E|t|':>9}  weakest term"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        spp = r["samples_per_period"]
        lines.append(
            f"{r['fs']:>8.0f} {f'{min(spp):.1f} / {max(spp):.1f}':>15} {r['max_pole_modulus']:>10.5f} "
            f"{r['min_pole_distance_to_1']:>12.4f} {r['b_over_a']:>8.3f} {r['cond']:>10.3g} "
            f"{r['cond_normalised']:>10.3g} {r['min_abs_t_oracle']:>9.2f}  {r['weakest_term']}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    """Print the conditioning table.

    Parameters
    ----------
    argv : sequence of str, optional
        Command-line arguments (default ``sys.argv[1:]``).
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20000, help="record length (default 20000)")
    parser.add_argument("--snr-db", type=float, default=10.0, help="output SNR in dB (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    parser.add_argument("--fs", type=float, nargs="+", default=list(FS_VALUES), help="sampling rates in Hz")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    rows = conditioning_table(args.fs, n=args.n, snr_db=args.snr_db, seed=args.seed)
    print(f"paper preset (0.3*u + tanh u, ZOH, feedthrough dropped), N = {args.n}, SNR = {args.snr_db:g} dB")
    print(format_table(rows))
    factor = np.sqrt(80000 / args.n)
    print(f"(min E|t| scales like sqrt(N): multiply by {factor:.2f} for N = 80,000)")
    print(f"elapsed {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
    main()
