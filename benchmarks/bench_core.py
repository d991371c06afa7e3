"""Core speed: regressor matrix + ELS, free-run simulation and one-step prediction at N = 80,000.

Targets (core issue): Ψ + ELS to convergence <= 0.3 s, free run of a 27-term model <= 0.1 s,
one-step prediction <= 0.1 s.  Data: the paper's aeroelastic system (20 Hz, 10 dB SNR) and the
27-term additive tanh candidate set.  Run: ``.venv/bin/python benchmarks/bench_core.py``.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from narmax import Design, NarmaxModel, extended_least_squares, parse_spec
from narmax.systems.aeroelastic import paper_preset


def best_of(fn, repeat: int = 5) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main(n: int = 80_000) -> None:
    system = paper_preset()
    record = system.simulate(n, snr_db=10.0, seed=0).to_record()
    cset = parse_spec("additive:nu=4,nz=4,ne=4,basis=tanh")
    warnings.simplefilter("ignore")
    for mode in ("regression",):
        def build_and_els(mode=mode):
            design = Design(cset.terms, record)
            return extended_least_squares(design, residuals=mode, max_iter=20)

        build_and_els()  # compile the numba kernels
        t, els = best_of(build_and_els, repeat=2)
        print(f"Psi + ELS ({mode}) N={n}: {t * 1e3:7.1f} ms for {els.iterations} iterations "
              f"({t / els.iterations * 1e3:.1f} ms/iteration), converged={els.converged}")
    t_build, design = best_of(lambda: Design(cset.terms, record))
    print(f"Psi of the fixed columns only:        {t_build * 1e3:7.1f} ms")
    model = NarmaxModel(cset.terms, els.theta)
    model.simulate(record)
    t, sim = best_of(lambda: model.simulate(record))
    print(f"free-run simulation, 27 terms:         {t * 1e3:7.1f} ms  (finite: {np.isfinite(sim[4:]).all()})")
    t, _ = best_of(lambda: model.predict(record))
    print(f"one-step prediction, 27 terms:         {t * 1e3:7.1f} ms")


if __name__ == "__main__":
    main()
