"""The sub-model fitter of structure detection: any subset of a design's columns from one factorisation.

Every structure-detection method fits many sub-models of one candidate set.  Refactoring an
``N × k`` regressor matrix for every sub-model (and every ELS iteration) costs ``O(N k²)`` each
time; here the process (non-noise) candidate columns are factorised once, ``Ψ_p = Q₀R₀``
(column-pivoted Householder QR, LAPACK ``geqp3``), and every least-squares fit works in
*compressed coordinates*:

* the process columns of any subset are ``Q₀ R₀[:, S]`` — their coordinates in the basis ``Q₀``
  are just columns of ``R₀``;
* the noise columns (rebuilt from the current prediction errors at every ELS iteration) are
  projected out of ``span(Q₀)`` by block Gram–Schmidt with re-orthogonalisation
  (``W = X_e − Q₀(Q₀ᵀX_e)``), and ``[W | y⊥]`` is reduced to its triangular factor;
* the whole augmented problem ``[Ψ_S | y]`` then has an ``m × (k+1)`` representation
  (``m`` = number of process candidates + number of noise columns of the subset) with the same
  Gram matrix, so the least-squares solution, RSS, covariance and rank test of the sub-model
  come from a tiny pivoted QR — the same arithmetic as a QR of ``[Ψ_S | y]`` itself, never the
  normal equations.

Only three kinds of work remain ``O(N)``: building the noise columns, projecting them
(``O(N k₀ kₑ)``), and forming the residuals.  Models without noise terms need no ``O(N)`` work
at all except the residuals.  Bootstrap replicates use the same pieces (:mod:`.bootstrap_kernel`).

:meth:`SubsetFitter.els` is the estimator of a sub-model with noise terms: ELS (the one loop of
:mod:`.els_loop` with the compressed least-squares step), prediction error (:func:`.pem.pem_fit`,
with the starts described in :meth:`SubsetFitter.prediction_error`), or ELS handed over to
prediction error by the rule of :mod:`.switch`.  Its results are :class:`~.fits.SubsetFit` /
:class:`~.fits.PemFit`, which share one interface.
"""

from __future__ import annotations

import contextlib
import hashlib

import numpy as np
import scipy.linalg
from scipy.linalg.lapack import dgeqrf as _dgeqrf

from ..errors import NarmaxError, ParameterError, RankDeficientError
from ..parallel import row_chunks, thread_map
from ..recursion import design_prediction_errors
from ..regressors import Design, _term_column, record_signals
from .cache import FitCache
from .els_loop import divergence_limit, els_loop, warn_not_converged
from .error_filter import FilteredColumns
from .fits import SubModelFit, SubsetFit
from .lstsq import check_full_rank, equilibrated_qr, numerical_rank
from .pem import PEM_MAX_ITER, PEM_STEP_TOL, PemFit, burn_in_mask, pem_fit
from .results import ELSResult, PEMResult
from .switch import els_stall_window, hands_over, one_step_estimator, raises_on_divergence

__all__ = ["SubsetFitter", "COARSE_ROWS"]

COARSE_ROWS = 10_000
"""Rows of the coarse fit that starts a cold prediction-error fit of longer data (``SubsetFitter.prediction_error``)."""


class SubsetFitter:
    """Least squares / ELS / prediction error of any subset of a :class:`~narmax.regressors.Design`'s columns.

    Parameters
    ----------
    design : Design
        Candidate terms and data.  The process (non-noise) columns are factorised once here.
    residuals : {"regression", "recursive"}, default "regression"
        How ELS forms each iteration's prediction errors (as in
        :func:`narmax.estimation.extended_least_squares`).
    stall_window : int, default 8
        Plain ELS stops early when it oscillates (:func:`narmax.estimation.els_loop.stalled`).
    estimator : {"auto", "els", "pem", "simulation"}, default "els"
        How sub-models with noise terms are estimated (:mod:`narmax.estimation.switch`; ``"simulation"``
        fits its sub-models as ``"auto"``: the simulation-error re-estimate is of the returned model): ELS (the
        paper's); prediction error by Gauss–Newton (:func:`narmax.estimation.pem.pem_fit`); or
        ``"auto"``: ELS, and prediction error from the first sub-model on which ELS stalls, diverges or
        hits its iteration limit (ELS's convergence condition is a property of the data's noise model,
        so one failure predicts the next).  A deliberately capped screening fit (stepwise's two
        iterations) that has not converged counts as a failure too: waiting for "ELS converged once"
        instead was tried and measured worse — on the aeroelastic system a one-noise-term model's ELS
        converges, the later capped fits then stay on non-converging ELS and 6 of 30 sampled
        realizations (N = 40,000–60,000) went from exact or over to under.
    cache : FitCache, optional
        Where cold fits are shared with other fitters of the same design (default: a private cache).

    Attributes
    ----------
    use_pem : bool
        Sub-models with noise terms are (now) estimated by prediction error.
    pem_keep : ndarray of bool or None
        Rows of the prediction-error criterion, once computed (:meth:`pem_rows`).
    n_ls, n_pem : int
        Diagnostics: compressed least-squares solves and cold prediction-error fits made.
    """

    def __init__(
        self,
        design: Design,
        residuals: str = "regression",
        stall_window: int = 8,
        estimator: str = "els",
        cache: FitCache | None = None,
    ) -> None:
        if residuals not in ("regression", "recursive"):
            raise ParameterError(f"residuals must be 'regression' or 'recursive', got {residuals!r}")
        self.estimator = one_step_estimator(estimator)  # "simulation": one-step fits by "auto" (see switch)
        self.use_pem = self.estimator == "pem"
        self.cache = FitCache() if cache is None else cache
        self.n_pem = 0
        self.pem_keep: np.ndarray | None = None
        self._coarse: SubsetFitter | None = None  # fitter of the first COARSE_ROWS rows
        self.design = design
        self.residual_mode = residuals
        self.stall_window = int(stall_window)
        self.y = design.target
        self.n = design.n_rows
        self.names = design.term_names
        self.noise_mask = design.noise_mask.copy()
        self.proc = np.flatnonzero(~self.noise_mask)
        self.pos = np.full(design.p, -1, dtype=int)
        self.pos[self.proc] = np.arange(self.proc.size)
        xp = design.matrix(None, self.proc)
        self.kp = int(self.proc.size)
        if self.kp:
            # equilibrated: pivot order and rank test independent of the columns' units
            q, r, perm, d = equilibrated_qr(xp)
            self.q0 = np.ascontiguousarray(q)
            self.r0 = np.empty_like(r)
            self.r0[:, perm] = r * d[perm][None, :]  # coordinates of the columns themselves in the basis q0
            self.r0_diag_perm = np.abs(np.diag(r))
            self.perm0 = perm
        else:
            self.q0 = np.zeros((self.n, 0))
            self.r0 = np.zeros((0, 0))
            self.r0_diag_perm = np.zeros(0)
            self.perm0 = np.zeros(0, dtype=int)
        self.qy = self.q0.T @ self.y
        yperp = self.y - self.q0 @ self.qy
        # re-orthogonalise y⊥ once ("twice is enough")
        c2 = self.q0.T @ yperp
        yperp -= self.q0 @ c2
        self.qy += c2
        self.yperp = yperp
        self.yy = float(self.y @ self.y)
        self.n_ls = 0

    # ------------------------------------------------------------------ full-set properties
    def process_rank(self, rtol: float | None = None) -> int:
        """Numerical rank of the process candidate columns (same rule as :func:`lstsq_qr`)."""
        if self.kp == 0:
            return 0
        return numerical_rank(self.r0_diag_perm, self.n, rtol)

    def noise_columns(
        self, eps: np.ndarray | None, cols: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Noise regressor columns ``cols`` built from prediction errors ``eps`` (zeros if None).

        Same values as ``design.matrix(eps, cols)``, written column by column into ``out``
        (Fortran order; allocated when omitted) without copying the rest of the design.
        """
        cols = np.asarray(cols, dtype=int)
        design = self.design
        if out is None:
            out = np.empty((self.n, cols.size), order="F")
        if eps is None:
            out[:] = 0.0
            return out
        caches = getattr(design, "_caches", None)
        if caches is None:  # pragma: no cover - other Design implementations
            out[:] = design.matrix(eps, cols)
            return out
        plan = FilteredColumns(design, cols)
        if plan.ok:  # each transform of the errors once over the whole signal, then sliced per lag (same bits)
            return plan.columns(eps, out)
        padded = design.pad_errors(eps)
        for r, e_full, lo, hi, base in zip(
            design.records, padded, design.offsets[:-1], design.offsets[1:], caches, strict=True
        ):
            sig = record_signals(r, e_full)
            cache = dict(base)
            for k, c in enumerate(cols):
                out[lo:hi, k] = _term_column(design.terms[c], sig, design.max_lag, r.n_samples, cache)
        return out

    # ------------------------------------------------------------------ compressed problems
    def _compress_noise(self, xe: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """Project noise columns out of span(Q₀); return (C, W or None, R of [W | y⊥]).

        Block classical Gram–Schmidt ``W = xe − Q₀C`` followed by a TSQR of ``[W | y⊥]``, both over
        fixed row blocks that run on worker threads (the blocks and the order in which their
        contributions are summed depend only on N, so results do not depend on the thread
        count).  When a column loses more than 99.99 % of its squared norm one Gram–Schmidt pass
        is no longer accurate to working precision, and a second pass runs; ``W`` is returned
        only in that case (otherwise it is recomputed on demand from ``xe`` and ``C``).
        """
        ke = xe.shape[1]
        chunks = row_chunks(self.n)
        wcopy = None
        if self.kp:
            parts = thread_map(lambda r: self.q0[r].T @ xe[r], chunks)
            c = parts[0]
            for part in parts[1:]:
                c = c + part
            before = np.einsum("ij,ij->j", xe, xe)
            after = np.maximum(before - np.einsum("ij,ij->j", c, c), 0.0)
            if np.any(after < 1e-4 * before):
                w = xe - self.q0 @ c
                c2 = self.q0.T @ w
                w -= self.q0 @ c2
                c += c2
                wcopy = np.asfortranarray(w)
        else:
            c = np.zeros((0, ke))

        def block(r: slice) -> np.ndarray:
            rows = r.stop - r.start
            a = np.empty((rows, ke + 1), order="F")
            if wcopy is not None:
                a[:, :ke] = wcopy[r]
            elif self.kp:
                np.subtract(xe[r], self.q0[r] @ c, out=a[:, :ke])
            else:
                a[:, :ke] = xe[r]
            a[:, ke] = self.yperp[r]
            if rows < ke + 1:
                return a
            qr, _tau, _work, info = _dgeqrf(a, overwrite_a=1)
            if info != 0:  # pragma: no cover - LAPACK argument errors only
                raise RuntimeError(f"LAPACK dgeqrf failed with info={info}")
            return np.triu(qr[: ke + 1, : ke + 1])

        rs = thread_map(block, chunks)
        if len(rs) == 1:
            return c, wcopy, rs[0]
        stacked = np.asfortranarray(np.vstack(rs))
        qr, _tau, _work, info = _dgeqrf(stacked, overwrite_a=1)
        if info != 0:  # pragma: no cover
            raise RuntimeError(f"LAPACK dgeqrf failed with info={info}")
        return c, wcopy, np.triu(qr[: ke + 1, : ke + 1])

    def compressed(self, cols: np.ndarray, eps: np.ndarray | None):
        """Compressed representation of ``[Ψ_S | y]``.

        Returns
        -------
        t : ndarray, shape (m, k)
            Coordinates of the sub-model's columns.
        b : ndarray, shape (m,)
            Coordinates of the target.
        rho2 : float
            Squared norm of the target outside the coordinate space.
        noise : tuple or None
            ``(xe, c, rw, w)`` as in :class:`SubsetFit`, None without noise columns.
        """
        cols = np.asarray(cols, dtype=int)
        is_noise = self.noise_mask[cols]
        ncols = cols[is_noise]
        ke = int(ncols.size)
        m = self.kp + ke
        t = np.zeros((m, cols.size))
        pidx = np.flatnonzero(~is_noise)
        if pidx.size:
            t[: self.kp, pidx] = self.r0[:, self.pos[cols[pidx]]]
        if ke:
            xe = self.noise_columns(eps, ncols)
            c, w, rw = self._compress_noise(xe)
            nidx = np.flatnonzero(is_noise)
            t[: self.kp, nidx] = c
            t[self.kp :, nidx] = rw[:ke, :ke]
            b = np.concatenate([self.qy, rw[:ke, ke]])
            rho2 = float(rw[ke, ke] ** 2)
            return t, b, rho2, (xe, c, rw, w)
        rho2 = float(self.yperp @ self.yperp)
        return t, self.qy.copy(), rho2, None

    def ls(self, cols, eps: np.ndarray | None = None, extra=()) -> SubsetFit:
        """Least squares of the columns ``cols`` (noise columns built from ``eps``).

        Parameters
        ----------
        cols : sequence of int
            Columns of the sub-model.
        eps : ndarray, optional
            Prediction errors for the noise columns.
        extra : sequence of int
            Further columns compressed along with ``cols`` (kept in ``fit.t`` so that sub-models
            of ``cols ∪ extra`` can later be solved by :meth:`refit` without O(N) work, and
            partial F statistics of the extra columns come for free).

        Raises
        ------
        RankDeficientError
            If the sub-model's regressor matrix is numerically rank deficient.
        """
        cols = np.asarray(cols, dtype=int)
        k = int(cols.size)
        if self.n <= k:
            raise RankDeficientError(
                f"least squares needs more rows than columns ({self.n} rows for {k} terms)"
            )
        in_cols = set(cols.tolist())
        ext = np.array([int(c) for c in extra if int(c) not in in_cols], dtype=int)
        all_cols = np.concatenate([cols, ext]).astype(int)
        t, b, rho2, noise = self.compressed(all_cols, eps)
        return self._solve(cols, t, all_cols, b, rho2, noise, eps, all_cols[self.noise_mask[all_cols]])

    def refit(self, fit: SubsetFit, cols) -> SubsetFit:
        """Least squares of ``cols`` ⊂ ``fit.t_cols`` with ``fit``'s noise regressors (no O(N) rebuild).

        The compressed coordinates of those columns are columns of ``fit.t``, so this is exact
        least squares of ``cols`` with the noise columns built from ``fit.eps_in``.
        """
        cols = np.asarray(cols, dtype=int)
        noise = None if fit.xe is None else (fit.xe, fit.c, fit.rw, fit.w)
        return self._solve(cols, fit.t, fit.t_cols, fit.b, fit.rho2, noise, fit.eps_in, fit.xe_cols)

    def _solve(self, cols, t_all, t_cols, b, rho2, noise, eps, xe_cols) -> SubsetFit:
        k = int(cols.size)
        self.n_ls += 1
        where_t = {int(c): i for i, c in enumerate(t_cols)}
        t = t_all[:, [where_t[int(c)] for c in cols]]
        xe, c, rw, w = noise if noise is not None else (None, None, None, None)
        extra = {
            "xe": xe,
            "c": c,
            "rw": rw,
            "w": w,
            "eps_in": eps,
            "t": t_all,
            "b": b,
            "rho2": rho2,
            "t_cols": np.asarray(t_cols, dtype=int),
            "xe_cols": None if xe_cols is None or xe is None else np.asarray(xe_cols, dtype=int),
        }
        if k == 0:
            res = self.y.copy()
            return SubsetFit(
                cols=cols,
                theta=np.zeros(0),
                residuals=res,
                rss=float(res @ res),
                dof=self.n,
                qa=np.zeros((t.shape[0], 0)),
                ra=np.zeros((0, 0)),
                pa=np.zeros(0, dtype=int),
                **extra,
            )
        qa, ra, pa, dt = equilibrated_qr(t)
        # the rank rule of lstsq_qr (on the equilibrated factor): relative to the largest pivot, tolerance max(N, k)·eps
        check_full_rank(ra, pa, self.n, [self.names[c] for c in cols])
        coef = scipy.linalg.solve_triangular(ra, qa.T @ b, check_finite=False) / dt[pa]
        ra = ra * dt[pa][None, :]  # T[:, pa] = qa @ ra
        theta = np.empty(k)
        theta[pa] = coef
        is_noise = self.noise_mask[cols]
        fitted = np.zeros(self.n)
        pidx = np.flatnonzero(~is_noise)
        if pidx.size:
            fitted = self.q0 @ (self.r0[:, self.pos[cols[pidx]]] @ theta[pidx])
        if is_noise.any():
            where = {int(cc): i for i, cc in enumerate(extra["xe_cols"])}
            coef = np.zeros(xe.shape[1])
            coef[[where[int(cc)] for cc in cols[is_noise]]] = theta[is_noise]
            fitted += xe @ coef
        res = self.y - fitted
        rss = float(res @ res)
        return SubsetFit(cols=cols, theta=theta, residuals=res, rss=rss, dof=self.n - k, qa=qa, ra=ra, pa=pa, **extra)

    # ------------------------------------------------------------------ estimators
    def els(
        self,
        cols,
        *,
        initial_errors: np.ndarray | None = None,
        start: SubModelFit | None = None,
        extra=(),
        max_iter: int = 50,
        tol: float = 1e-6,
        warn: bool = True,
        pem_step_tol: float | None = None,
        pem_extrapolate: bool = False,
        pem_full_steps: int | None = None,
    ) -> SubModelFit:
        """Estimate the sub-model ``cols`` with the fitter's estimator (least squares without noise terms).

        Parameters
        ----------
        cols : sequence of int
            Design columns.
        initial_errors : ndarray, optional
            Warm start (e.g. the previous elimination step's prediction errors); default: the
            residuals of least squares on the sub-model's process terms.
        start : SubsetFit or PemFit, optional
            A fit of another sub-model (e.g. the previous elimination step).  For ELS the first
            iteration is then the exact :meth:`refit` of ``start`` — least squares with ``start``'s noise
            regressors, no O(N) rebuild — tested for convergence like any ELS iteration, whenever
            ``start.can_refit(cols, extra)``; a prediction-error fit starts from ``start``'s estimate
            (:meth:`prediction_error`).
        extra : sequence of int
            Columns compressed along with the sub-model at every iteration (see :meth:`ls`).
        max_iter : int, default 50
            Maximum number of least-squares refits.
        tol : float, default 1e-6
            Convergence test ‖ε_k − ε_{k−1}‖ / ‖ε_k‖ < tol.
        warn : bool, default True
            Warn (:class:`~narmax.estimation.ConvergenceWarning`) when plain ELS does not converge.
        pem_step_tol : float, optional
            Convergence test of a prediction-error fit, in standard errors per step (default
            :data:`~narmax.estimation.pem.PEM_STEP_TOL`; larger for screening fits).
        pem_extrapolate : bool, default False
            A prediction-error fit extrapolates linearly converging steps (screening fits;
            :func:`~narmax.estimation.pem.pem_fit`).
        pem_full_steps : int, optional
            Once the fitter estimates by prediction error: at most this many Gauss–Newton steps on all rows
            (:meth:`prediction_error`; screening fits).

        Returns
        -------
        SubsetFit or PemFit
        """
        cols = np.asarray(cols, dtype=int)
        if max_iter < 1:
            raise ParameterError(f"max_iter must be >= 1, got {max_iter}")
        noise = self.noise_mask[cols]
        extra = [int(c) for c in extra]
        if not noise.any():
            fit = self.ls(cols, None, [c for c in extra if not self.noise_mask[c]])
            if any(self.noise_mask[c] for c in extra):
                fit = self.ls(cols, fit.residuals, extra)  # same θ; noise candidates from its residuals
            return fit
        if self.use_pem:
            return self.prediction_error(cols, start, initial_errors, max_iter, pem_step_tol, pem_extrapolate,
                                         pem_full_steps)
        if self.estimator == "auto" and start is None and initial_errors is None and not extra:
            # a cold "auto" fit is the same computation in every fitter of this design: share it
            key = ("auto", self.residual_mode, tuple(int(c) for c in cols), max_iter, tol, pem_step_tol,
                   pem_extrapolate)
            fit = self.cache.get(self.design, key)
            if fit is None:
                fit = self.cache.put(
                    self.design,
                    key,
                    self._els_iterations(
                        cols, None, None, extra, max_iter, tol, warn, pem_step_tol, pem_extrapolate
                    ),
                )
            self.use_pem = self.use_pem or fit.estimator == "pem"
            return fit
        return self._els_iterations(
            cols, start, initial_errors, extra, max_iter, tol, warn, pem_step_tol, pem_extrapolate
        )

    def _els_iterations(
        self, cols, start, initial_errors, extra, max_iter, tol, warn, pem_step_tol, pem_extrapolate=False
    ) -> SubModelFit:
        """The ELS loop of :meth:`els`, handed over to prediction error by the switch rule."""
        noise = self.noise_mask[cols]
        first = None
        if start is not None and start.can_refit(cols, extra):
            first = self.refit(start, cols)
            eps = start.eps_in
        elif initial_errors is None:
            eps = self.ls(cols[~noise]).residuals
        else:
            eps = np.asarray(initial_errors, dtype=float)
        if self.residual_mode == "regression":
            errors_of = _residuals_of
        else:
            def errors_of(fit: SubsetFit) -> np.ndarray:
                return design_prediction_errors(self.design, cols, fit.theta)

        run = els_loop(
            lambda e: self.ls(cols, e, extra),
            errors_of,
            eps,
            max_iter=max_iter,
            tol=tol,
            stall_window=els_stall_window(self.estimator, self.stall_window),
            limit=divergence_limit(self.yy),
            first=first,
            raise_on_divergence=raises_on_divergence(self.estimator),
        )
        fit = run.fit
        if hands_over(self.estimator, run):
            self.use_pem = True
            return self.prediction_error(cols, fit, None, max_iter, pem_step_tol, pem_extrapolate)
        if not run.converged and warn:
            it = run.iterations
            warn_not_converged(it if it < max_iter else None, max_iter, run.changes, tol, stacklevel=3)
        fit.iterations = run.iterations
        fit.converged = run.converged
        fit.changes = run.changes
        if self.residual_mode == "recursive":
            fit.errors = run.errors
        return fit

    def prediction_error(
        self,
        cols,
        start: SubModelFit | None = None,
        initial_errors: np.ndarray | None = None,
        max_iter: int = 50,
        step_tol: float | None = None,
        extrapolate: bool = False,
        full_steps: int | None = None,
    ) -> PemFit:
        """Prediction-error fit of ``cols``, started from ``start`` (its θ on the common columns).

        * A prediction-error ``start`` (the previous step of a selection) gives a warm start:
          :meth:`PemFit.pem_start` (dropped terms projected out, new ones at zero); a model with a new
          term first finds its way on the coarse rows (below).  Warm fits are shared through the
          fitter's :class:`FitCache` too, keyed by the bits of the start (the same elimination step of
          another method on the same design).
        * Otherwise the fit is *cold*: it starts from ``start``'s estimate when given (the ELS iterate
          that handed over), else from least squares with ``initial_errors`` or on the process terms.
          On data at least four times longer than :data:`COARSE_ROWS` the start is first refined on
          those rows: from the least-squares start Gauss–Newton needs 10–15 steps to move the noise
          model next to the unit circle (measured on the aeroelastic system), and on a quarter of the
          rows or less they cost a quarter or less; the full-data fit then takes two or three.  Cold
          fits are shared through the fitter's :class:`FitCache`.

        Parameters
        ----------
        cols : sequence of int
            Design columns.
        start : SubsetFit or PemFit, optional
            The fit to start from.
        initial_errors : ndarray, optional
            Prediction errors for the noise regressors of a least-squares start.
        max_iter : int, default 50
            Iteration limit (at most :data:`~narmax.estimation.pem.PEM_MAX_ITER` Gauss–Newton steps).
        step_tol : float, optional
            Convergence test in standard errors per step (default
            :data:`~narmax.estimation.pem.PEM_STEP_TOL`).
        extrapolate : bool, default False
            Extrapolate linearly converging Gauss–Newton steps (:func:`~narmax.estimation.pem.pem_fit`).
        full_steps : int, optional
            On data long enough for the coarse rows (at least 4 × :data:`COARSE_ROWS`): at most this many
            Gauss–Newton steps on all rows, the coarse fit of a model with new terms still run to its test.  For
            stepwise's screening fits, whose stopping decision is re-taken on a converged fit.  Measured paired on
            the study's realizations (docs/montecarlo.md §2): the same terms in every N = 80,000 realization of
            the sample with 18 % less stepwise CPU; on shorter data, without the coarse rows, the cap changed 32
            of 180 choices (exact 6 times lost, twice gained), so it does not act there.

        Returns
        -------
        PemFit
        """
        cols = np.asarray(cols, dtype=int)
        iters = min(max_iter, PEM_MAX_ITER)
        opts = {"max_iter": iters, "step_tol": PEM_STEP_TOL if step_tol is None else float(step_tol)}
        if extrapolate:
            opts["extrapolate"] = True
        full_opts = opts
        if full_steps is not None and self._coarse_fitter() is not None:
            iters = min(iters, int(full_steps))
            full_opts = dict(opts, max_iter=iters)
        keep = self.pem_rows()
        theta0 = None if start is None else start.pem_start(cols)
        if theta0 is not None:
            # a warm fit depends on its start only through the start's columns, θ and Gram factor
            # (pem_start): the same step of another method on this design finds it computed
            warm_key = ("pem-warm", self.residual_mode, tuple(int(c) for c in cols), iters, opts["step_tol"],
                        extrapolate, tuple(int(c) for c in start.cols),
                        hashlib.sha1(start.theta.tobytes() + np.asarray(start.r).tobytes()).digest())
            fit = self.cache.get(self.design, warm_key)
            if fit is not None:
                return fit
            if set(int(c) for c in cols) - set(int(c) for c in start.cols):
                # a new term starts at zero, possibly far from its estimate (a new noise lag moves the
                # whole noise model): find the way on the coarse rows first
                theta0 = self._coarse_start(cols, theta0, opts)
            return self.cache.put(self.design, warm_key, pem_fit(self, cols, theta0, keep=keep, **full_opts),
                                  warm=True)
        key = ("pem", self.residual_mode, tuple(int(c) for c in cols), iters, opts["step_tol"], extrapolate,
               None if start is None else (tuple(int(c) for c in start.cols), start.theta.tobytes()),
               None if initial_errors is None else hashlib.sha1(np.asarray(initial_errors).tobytes()).digest())
        fit = self.cache.get(self.design, key)
        if fit is not None:
            return fit
        if start is not None and start.k:
            theta0 = start.theta_on(cols)
        else:
            proc = cols[~self.noise_mask[cols]]
            theta0 = (self.ls(cols, initial_errors) if initial_errors is not None else self.ls(proc)).theta_on(cols)
        theta0 = self._coarse_start(cols, theta0, opts)
        self.n_pem += 1
        return self.cache.put(self.design, key, pem_fit(self, cols, theta0, keep=keep, **full_opts))

    def _coarse_start(self, cols: np.ndarray, theta0: np.ndarray, opts: dict) -> np.ndarray:
        """``theta0`` refined by a prediction-error fit on the coarse rows (unchanged for short data or on failure)."""
        coarse = self._coarse_fitter()
        if coarse is None:
            return theta0
        with contextlib.suppress(NarmaxError, np.linalg.LinAlgError):
            return pem_fit(coarse, cols, theta0, keep=coarse.pem_rows(), **opts).theta
        return theta0

    def pem_rows(self) -> np.ndarray:
        """Rows of the prediction-error criterion: all but a start-up burn-in (the same for every sub-model).

        The burn-in (:func:`narmax.estimation.pem.burn_in_mask`) follows the AR polynomial of least
        squares on all process candidates: a property of the data, not of the sub-model, so every
        sub-model and every method is judged on the same rows.
        """
        if self.pem_keep is None:
            cols = self.independent_process_columns()
            theta = self.ls(cols).theta if cols.size else np.zeros(0)
            self.pem_keep = burn_in_mask(self.design, cols, theta)
        return self.pem_keep

    def independent_process_columns(self) -> np.ndarray:
        """The process candidates, less those that the pivoted QR finds linearly dependent on the others.

        All of them when the process regressors have full rank; otherwise the first ``rank`` pivots (in
        column order) — e.g. for a held (piecewise constant) input, whose lag products alias exactly.
        """
        rank = self.process_rank()
        if rank == self.kp:
            return self.proc
        return self.proc[np.sort(self.perm0[:rank])]

    def _coarse_fitter(self) -> SubsetFitter | None:
        """A fitter of the first ``COARSE_ROWS`` rows (records in order; built once), or None for short data."""
        if self.n < 4 * COARSE_ROWS:
            return None
        if self._coarse is not None:
            return self._coarse
        design = self.design
        records, rows = [], 0
        for r in design.records:
            take = min(r.n_samples - design.max_lag, COARSE_ROWS - rows)
            if take <= 10 * max(design.max_lag, 1):
                break
            records.append(r.slice(0, design.max_lag + take))
            rows += take
            if rows >= COARSE_ROWS:
                break
        if not records:
            return None
        coarse = Design(design.terms, records, max_lag=design.max_lag)
        self._coarse = SubsetFitter(coarse, self.residual_mode, self.stall_window, estimator="pem")
        return self._coarse

    # ------------------------------------------------------------------ results
    def result(self, fit: SubModelFit) -> ELSResult | PEMResult:
        """The public result of a sub-model fit (:class:`ELSResult` or :class:`PEMResult`).

        Parameters
        ----------
        fit : SubsetFit or PemFit
            The sub-model.
        """
        return fit.to_result(self)


def _residuals_of(fit: SubsetFit) -> np.ndarray:
    return fit.residuals
