"""What TrajectoryGP and SparseTrajectoryGP share: the estimator contract, the learned state, save / load.

As scikit-learn's estimators: the constructor stores the settings (the hyperparameters alpha1, alpha2, theta,
beta among them, None = "not set") and ``fit`` writes the learned state, with a trailing underscore:
``hyperparameters_`` (a complete :class:`~humanpred.gp.hyperparameters.Hyperparameters`, also read as
``alpha1_``, ``alpha2_``, ``theta_`` (T, d), ``beta_``), ``X_train_``, ``Y_train_``, ``window_shape_`` (T, d),
``n_features_in_`` (T*d), ``n_outputs_`` (k), ``bounds_`` (the search box) and ``fit_info_`` (the layout of
:data:`humanpred.gp.optimize.FIT_INFO_KEYS`). Every fit starts from the settings, so fitting the same data again
gives the same model; a setting changed by hand takes effect at the next fit. The learned hyperparameters
change only through :meth:`WindowGP.set_log_hyperparameters`, which refactorises.

A model file is npz + a JSON header (no pickle): the settings, the given and the learned hyperparameters,
``fit_info_`` and the arrays a fitted model is restored from (:meth:`WindowGP._fitted_arrays`: the exact GP's
training windows, whose factorisation is recomputed on load; the sparse GP's inducing windows and posterior).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

import humanpred.gp.kernel as gk
from humanpred._io import atomic_savez, read_npz_header
from humanpred.errors import InputError, ModelFileError, NotFittedError
from humanpred.gp.checks import check_query_windows, check_training_data
from humanpred.gp.hyperparameters import Hyperparameters, check_bounds_setting


class WindowGP:
    """Base of the GPs from windows (N, T, d) to outputs (N, k) with the kernel of eq. (1) (see the module).

    A subclass sets FORMAT, FORMAT_VERSION, OBJECTIVE (the ``fit_info_["objective"]`` name) and SETTINGS (its
    constructor's settings besides the hyperparameters, as saved), and implements ``fit``, ``_factorize(hyper,
    warn)`` (which sets ``hyperparameters_`` last), ``_kstar(Xs)``, ``_centres()`` and ``_posterior_weights()``.
    """

    FORMAT: ClassVar[str]
    FORMAT_VERSION: ClassVar[int]
    OBJECTIVE: ClassVar[str]
    SETTINGS: ClassVar[tuple[str, ...]]
    #: weighted centres (N_c, k F) above this many entries are not cached (the Jacobian loops over outputs)
    MAX_WEIGHTED_CENTRES: ClassVar[float] = np.inf

    def _store_hyperparameters(self, alpha1: float | None, alpha2: float | None, theta: np.ndarray | None,
                               beta: float | None, bounds: dict[str, tuple[float, float]] | None) -> None:
        """Check and store the hyperparameter settings (None = not set) and the ``bounds`` setting."""
        given = Hyperparameters(alpha1, alpha2, theta, beta)
        self.alpha1, self.alpha2, self.beta = given.alpha1, given.alpha2, given.beta
        self.theta = None if given.theta is None else np.array(given.theta)
        self.bounds = check_bounds_setting(bounds)

    def _given(self) -> Hyperparameters:
        """The hyperparameter settings as they are now (checked)."""
        return Hyperparameters(self.alpha1, self.alpha2, self.theta, self.beta)

    # ------------------------------------------------------------------ the learned state
    @property
    def is_fitted(self) -> bool:
        return getattr(self, "hyperparameters_", None) is not None

    def _require_fit(self) -> None:
        if not self.is_fitted:
            raise NotFittedError(f"this {type(self).__name__} is not fitted yet: call fit first")

    def _learned(self) -> Hyperparameters:
        self._require_fit()
        return self.hyperparameters_

    alpha1_ = property(lambda self: self._learned().alpha1, doc="the fitted alpha1 of eq. (1)")
    alpha2_ = property(lambda self: self._learned().alpha2, doc="the fitted alpha2 of eq. (1)")
    theta_ = property(lambda self: self._learned().theta, doc="the fitted Theta (T, d) of eq. (1), read-only")
    beta_ = property(lambda self: self._learned().beta, doc="the fitted noise precision")

    @property
    def log_hyperparameters(self) -> np.ndarray:
        """The fitted [log a1, log a2, log Theta.ravel() (T*d, row-major over (t, j)), log beta]  (T*d + 3,)."""
        return self._learned().log_vector()

    def set_log_hyperparameters(self, vec: np.ndarray) -> None:
        """Replace the fitted hyperparameters by a log vector (layout of ``log_hyperparameters``) and
        refactorise (the training and inducing windows stay)."""
        self._require_fit()
        self._factorize(Hyperparameters.from_log_vector(vec, self.window_shape_), warn=True)

    def ard_weights(self) -> np.ndarray:
        """The kernel's inverse squared lengthscales w_f = alpha2 theta_f of eq. (1), over the flattened window
        (T d,) (normalised input units)."""
        self._require_fit()
        return self._w

    # ------------------------------------------------------------------ fitting
    def _set_training_data(self, X: Any, Y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Check X (N, T, d), Y (N, k) and store them with the centred flattened windows ``_Xc`` (N, F); the GP
        is unfitted until ``_factorize`` succeeds. Returns the checked (X, Y)."""
        X, Y = check_training_data(X, Y)
        N, T, d = X.shape
        self._given().check_shape((T, d))
        self.__dict__.pop("hyperparameters_", None)
        self.__dict__.pop("fit_info_", None)
        self.X_train_, self.Y_train_ = X.copy(), Y.copy()
        self.window_shape_, self.n_features_in_, self.n_outputs_ = (T, d), T * d, Y.shape[1]
        Xf = X.reshape(N, T * d)
        self._mu = Xf.mean(axis=0)
        self._Xc = Xf - self._mu
        self._weighted_by_dtype: dict[np.dtype, np.ndarray | None] = {}
        return X, Y

    def _restore(self, hyper: Hyperparameters, arrays: dict[str, np.ndarray]) -> None:
        """The fitted state from the stored arrays (:meth:`_fitted_arrays`) and learned hyperparameters (no
        search): here the training windows, refactorised."""
        self._set_training_data(arrays["X_train"], arrays["Y_train"])
        self._factorize(hyper, warn=True)

    # ------------------------------------------------------------------ prediction shared by both GPs
    def _flat(self, X: Any) -> np.ndarray:
        """Query windows (M, T, d), checked, as centred flattened rows (M, F)."""
        X = check_query_windows(X, self.window_shape_)
        return X.reshape(len(X), -1) - self._mu

    def mean_unchecked(self, X: np.ndarray) -> np.ndarray:
        """The predictive mean (M, k) of windows X (M, T, d) already checked by the caller (finite float64 of the
        trained shape): the inner loop of rollouts, without :meth:`predict`'s input checks."""
        self._require_fit()
        return self._kstar(X.reshape(len(X), -1) - self._mu) @ self._posterior_weights()

    def predict_mean_jacobian(self, X: np.ndarray, dtype: type | str = "auto") -> tuple[np.ndarray, np.ndarray]:
        """Mean (M, k) and dmean (M, k, T, d) = d mean[m, c] / d X[m] alone (no variance): what a solver's
        curvature model needs. The Jacobian's O(M N_c k T d) product (N_c training or inducing windows) is made
        in ``dtype``: np.float32 takes about half the time, with a relative rounding of ~2 eps32 max|weights|
        (the weights cancel in the sum); np.float64 gives the values of ``predict_with_gradients`` (to ~1e-12);
        "auto" (the default) takes float32 where that rounding is at most
        :data:`humanpred.gp.kernel.F32_JACOBIAN_TOL`. The mean is float64."""
        self._require_fit()
        Xs = self._flat(X)
        (T, d), k = self.window_shape_, self.n_outputs_
        Ks = self._kstar(Xs)
        weights = self._posterior_weights()
        mean = Ks @ weights
        wc = self._weighted_centres(gk.jacobian_dtype(dtype, weights))
        return mean, gk.mean_jacobian(Xs, Ks, self._centres(), weights, mean, self._w, wc).reshape(len(Xs), k, T, d)

    def _weighted_centres(self, dtype: np.dtype) -> np.ndarray | None:
        """weights (x) centres (N_c, k F) for the mean's Jacobian, cached per dtype (None above the size cap)."""
        C, W = self._centres(), self._posterior_weights()
        if C.size * W.shape[1] > self.MAX_WEIGHTED_CENTRES:
            return None
        if dtype not in self._weighted_by_dtype:
            self._weighted_by_dtype[dtype] = (W[:, :, None] * C[:, None, :]).reshape(len(C), -1).astype(dtype)
        return self._weighted_by_dtype[dtype]

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """(JSON-serialisable dict, dict of arrays): settings, hyperparameters, and when fitted the learned
        hyperparameters, training windows, ``fit_info_`` and the subclass's arrays."""
        given, arrays = self._given().to_state("theta")
        settings = {name: getattr(self, name) for name in self.SETTINGS}
        settings["verbose"] = bool(settings["verbose"])
        header: dict[str, Any] = {"format": self.FORMAT, "format_version": self.FORMAT_VERSION, "settings": settings,
                                  "hyperparameters": given, "fitted": self.is_fitted, "learned": None, "fit_info": {}}
        if self.is_fitted:
            header["learned"], learned = self.hyperparameters_.to_state("theta_")
            header["fit_info"] = self.fit_info_
            arrays.update(learned, **self._fitted_arrays())
        return header, arrays

    def _fitted_arrays(self) -> dict[str, np.ndarray]:
        """The arrays a fitted model is restored from: here the training windows ``X_train`` (N, T, d) and outputs
        ``Y_train`` (N, k) (the factorisation is recomputed on load)."""
        return {"X_train": self.X_train_, "Y_train": self.Y_train_}

    @classmethod
    def from_state_dict(cls, header: dict[str, Any], arrays: dict[str, np.ndarray]) -> WindowGP:
        """Rebuild a model from ``state_dict()``; a fitted one gets its factorisation recomputed from the stored
        windows and learned hyperparameters, so its predictions equal the original's."""
        version = header.get("format_version") if isinstance(header, dict) else None
        if isinstance(header, dict) and header.get("format") == cls.FORMAT and version != cls.FORMAT_VERSION:
            raise ModelFileError(f"{cls.__name__} state of format version {version!r}; this humanpred reads version "
                                 f"{cls.FORMAT_VERSION} only: refit the model")
        try:
            if header["format"] != cls.FORMAT:
                raise ValueError(f"format {header['format']!r} is not {cls.FORMAT!r}")
            settings = dict(header["settings"])
            if set(settings) != set(cls.SETTINGS):
                raise KeyError(f"settings {sorted(settings)} differ from {sorted(cls.SETTINGS)}")
            given = Hyperparameters.from_state(header["hyperparameters"], arrays, "theta")
            gp = cls(alpha1=given.alpha1, alpha2=given.alpha2, theta=given.theta, beta=given.beta, **settings)
            if header["fitted"]:
                learned = Hyperparameters.from_state(header["learned"], arrays, "theta_")
                gp._restore(learned, arrays)
                gp.fit_info_ = dict(header["fit_info"])
        except (KeyError, TypeError, ValueError, AttributeError, InputError) as exc:
            raise ModelFileError(f"{cls.__name__} state is incomplete or inconsistent ({type(exc).__name__}: "
                                 f"{exc}); re-save the model") from None
        return gp

    def save(self, path: str | Path) -> Path:
        """Write the model to ``path`` (npz + JSON header, no pickle), atomically; returns the path."""
        header, arrays = self.state_dict()
        path = Path(path)
        atomic_savez(path, {"header": np.array(json.dumps(header)), **arrays})
        return path

    @classmethod
    def load(cls, path: str | Path) -> WindowGP:
        """Read a model written by ``save`` (the class's FORMAT, FORMAT_VERSION).

        Raises ModelFileError for a missing, corrupted, foreign, older or newer file."""
        path = Path(path)
        header, z = read_npz_header(path, cls.FORMAT, cls.FORMAT_VERSION)
        with z:
            try:
                arrays = {name: z[name] for name in z.files if name != "header"}
            except Exception as exc:  # noqa: BLE001 - a damaged member means a bad file
                raise ModelFileError(f"{path}: unreadable array ({type(exc).__name__}: {exc})") from None
        try:
            return cls.from_state_dict(header, arrays)
        except ModelFileError as exc:
            raise ModelFileError(f"{path}: {exc}") from None
