"""A linear SVM with probability outputs, stored as plain arrays.

Training (scikit-learn): features are standardized; a one-vs-rest
``LinearSVC`` (class_weight="balanced") is fitted on all the data; the
probability outputs come from a multinomial logistic calibration of the SVM
decision values, fitted on 3-fold cross-validated decision values (Platt's
idea generalised to several classes, so the calibration never sees the
decision values of samples the SVM was trained on).

Inference is two matrix products and a softmax in numpy, from arrays alone:
no pickle, no scikit-learn at run time.
"""
from __future__ import annotations

import numpy as np


class LinearProbSVM:
    ARRAYS = ("mean", "scale", "W", "b", "A", "a0")

    def __init__(self, classes, mean, scale, W, b, A, a0):
        self.classes = list(classes)
        self.mean = np.asarray(mean, np.float32)
        self.scale = np.asarray(scale, np.float32)
        self.W = np.asarray(W, np.float32)
        self.b = np.asarray(b, np.float32)
        self.A = np.asarray(A, np.float64)
        self.a0 = np.asarray(a0, np.float64)
        D, C = self.mean.shape[0], len(self.classes)
        shapes = {"scale": (self.scale.shape, (D,)), "W": (self.W.shape, (self.W.shape[0], D)),
                  "b": (self.b.shape, (self.W.shape[0],)), "A": (self.A.shape, (C, self.W.shape[0])),
                  "a0": (self.a0.shape, (C,))}
        bad = [f"{k} {got} (expected {want})" for k, (got, want) in shapes.items() if got != want]
        if bad:
            raise ValueError("inconsistent classifier arrays: " + ", ".join(bad))
        if not (self.scale > 0).all() or not all(np.isfinite(a).all() for a in (self.mean, self.scale, self.W,
                                                                                   self.b, self.A, self.a0)):
            raise ValueError("classifier arrays hold NaN, infinite or non-positive scale values")
        # fold the standardization into the SVM weights once
        self._Wt = (self.W / self.scale[None, :]).T.astype(np.float32)
        self._b = (self.b - (self.W * (self.mean / self.scale)[None, :]).sum(1)).astype(np.float32)

    @property
    def dim(self) -> int:
        return int(self.mean.shape[0])

    def decision(self, X: np.ndarray) -> np.ndarray:
        return np.asarray(X, np.float32) @ self._Wt + self._b

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, np.float32)
        if X.ndim == 1:
            X = X[None]
        if X.shape[1] != self.dim:
            raise ValueError(f"features have {X.shape[1]} columns, the classifier expects {self.dim}")
        d = self.decision(X).astype(np.float64)
        z = d @ self.A.T + self.a0
        z -= z.max(1, keepdims=True)
        e = np.exp(z)
        return e / e.sum(1, keepdims=True)

    def arrays(self) -> dict:
        return {k: getattr(self, k) for k in self.ARRAYS}

    @classmethod
    def from_arrays(cls, classes, arrays: dict) -> "LinearProbSVM":
        return cls(classes, *(arrays[k] for k in cls.ARRAYS))

    # ------------------------------------------------------------ training
    @classmethod
    def fit(cls, X: np.ndarray, y: np.ndarray, classes, C: float = 0.1, seed: int = 0, folds: int = 3,
            groups=None) -> "LinearProbSVM":
        """Fit on features X (n, D) and labels y (indices into ``classes``).

        ``groups`` (one label per sample, e.g. the room instance a frame shows): the calibration's folds
        never split a group, so the calibration sees decision values of rooms the SVM has not seen, as at
        run time. Without groups, neighbouring frames of one room land in different folds and the
        probabilities come out over-confident on unseen rooms."""
        from sklearn.linear_model import LogisticRegression
        from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold, cross_val_predict
        from sklearn.svm import LinearSVC

        X = np.asarray(X, np.float64)
        y = np.asarray(y, np.int64)
        present = np.unique(y)
        if len(present) < 2:
            raise ValueError(f"training needs at least two classes with samples; got {[classes[i] for i in present]}")
        mean = X.mean(0)
        scale = X.std(0)
        scale[scale < 1e-6] = 1.0
        Xs = (X - mean) / scale
        svm = LinearSVC(C=C, class_weight="balanced", max_iter=20000, random_state=seed)
        svm.fit(Xs, y)
        W, b = svm.coef_, svm.intercept_
        if len(present) == 2:  # one decision column: make it two (−d, d)
            W, b = np.vstack([-W, W]), np.concatenate([-b, b])
        counts = np.bincount(y, minlength=len(classes))
        k = int(min(folds, counts[present].min()))
        if groups is not None:
            groups = np.asarray(groups)
            # groups per class bound the folds: every class needs a group in each fold
            k = int(min(folds, min(len(np.unique(groups[y == c])) for c in present)))
        if k >= 2:
            cv = (StratifiedKFold(n_splits=k, shuffle=True, random_state=seed) if groups is None
                  else StratifiedGroupKFold(n_splits=k, shuffle=True, random_state=seed))
            d = cross_val_predict(LinearSVC(C=C, class_weight="balanced", max_iter=20000, random_state=seed),
                                  Xs, y, groups=groups, cv=cv, method="decision_function")
        else:  # too few samples of some class to cross-validate: calibrate in-sample
            d = Xs @ svm.coef_.T + svm.intercept_
        if d.ndim == 1:
            d = d[:, None]
        if d.shape[1] == 1:
            d = np.hstack([-d, d])
        lr = LogisticRegression(C=1.0, max_iter=5000)
        lr.fit(d, y)
        A = np.zeros((len(classes), W.shape[0]))
        a0 = np.full(len(classes), -30.0)  # classes without samples: never predicted
        coef, icpt = lr.coef_, lr.intercept_
        if len(lr.classes_) == 2:  # sklearn gives one row for a binary problem
            coef, icpt = np.vstack([-coef / 2, coef / 2]), np.array([-icpt[0] / 2, icpt[0] / 2])
        for r, c in enumerate(lr.classes_):
            A[c], a0[c] = coef[r], icpt[r]
        return cls(classes, mean, scale, W, b, A, a0)
