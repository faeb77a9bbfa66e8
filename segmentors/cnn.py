"""The paper's first segmentor: a 1-D convolutional network (Or et al., section II-D-1).

The paper lists the layers (a linear layer; Conv1D of 64, 128 and 1024 channels with
kernels 3, 5 and 7; batch normalisation and ReLU after every convolution; mean pooling)
but its figure is missing. The reading implemented here, :class:`CNNNet`:

1. a linear layer applied at every time step, mapping the input channels to ``embed``
   features (a learned mixing of the axes: it lets the network undo the unknown yaw of
   the phone in the level frame);
2. Conv1D(embed -> 64, k=3) -> BatchNorm -> ReLU, Conv1D(64 -> 128, k=5) -> BN -> ReLU,
   Conv1D(128 -> 1024, k=7) -> BN -> ReLU, all with 'same' padding so that any window
   length works;
3. mean pooling over time (global average), then a linear layer to the classes.

Mean pooling at the end, rather than between convolutions, is the reading that keeps a
40-sample window meaningful after three convolutions and gives a network that does not
depend on the window length.
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import torch
from sklearn.base import BaseEstimator, ClassifierMixin
from torch import nn

from ._persist import check_meta, versions
from ._validation import check_fitted, check_labels, check_shape_matches, check_windows
from .calibration import expected_calibration_error, fit_temperature

__all__ = ["CNNNet", "CNNSegmentor"]


class CNNNet(nn.Module):
    """The network. Input layout ``(batch, channels, time)``; output logits ``(batch, n_classes)``."""

    def __init__(self, n_channels: int, n_classes: int, embed: int = 32,
                 widths: tuple = (64, 128, 1024), kernels: tuple = (3, 5, 7)):
        super().__init__()
        self.embed = nn.Linear(n_channels, embed)
        layers = []
        c_in = embed
        for w, k in zip(widths, kernels):
            layers += [nn.Conv1d(c_in, w, kernel_size=k, padding=k // 2), nn.BatchNorm1d(w), nn.ReLU()]
            c_in = w
        self.features = nn.Sequential(*layers)
        self.head = nn.Linear(c_in, n_classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.embed(x.transpose(1, 2)).transpose(1, 2)  # per-time-step linear layer
        x = self.features(x)
        return self.head(x.mean(dim=2))


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


class CNNSegmentor(ClassifierMixin, BaseEstimator):
    """scikit-learn style wrapper that trains :class:`CNNNet` and calibrates its outputs.

    Parameters
    ----------
    epochs : int
        Training epochs (the paper: 200).
    lr : float
        Adam learning rate (the paper: 1e-3).
    lr_step : int
        Multiply the learning rate by ``lr_gamma`` every ``lr_step`` epochs (paper: 50, 0.1).
    lr_gamma : float
    batch_size : int
    weight_decay : float
    embed : int
        Width of the first (linear) layer.
    widths, kernels : tuple of int
        Convolution channels and kernel sizes (the paper: 64, 128, 1024 and 3, 5, 7).
    early_stopping : bool
        Stop when the validation loss has not improved for ``patience`` epochs, and keep the
        best weights. Needs a validation set: ``fit(..., X_val=, y_val=)`` or
        ``validation_fraction``.
    patience : int
    validation_fraction : float
        Share of the training windows held out when no validation set is given (0: none).
    calibrate : bool
        Fit a temperature on the validation set (when there is one).
    random_state : int
        Seeds the weights' initialisation, the shuffling and the validation split, through
        local generators (torch's global random state is left as it was); on the CPU,
        training is bit-for-bit reproducible.
    device : str
        'auto' (the GPU when present), 'cpu' or 'cuda'.
    progress : bool
        Show a tqdm progress bar.
    preprocess : dict or None
        The preprocessing parameters the windows came from; stored with the model.

    Attributes
    ----------
    classes_, n_samples_, n_channels_, net_, temperature_, history_, calibration_
    """

    def __init__(self, *, epochs: int = 200, lr: float = 1e-3, lr_step: int = 50, lr_gamma: float = 0.1,
                 batch_size: int = 128, weight_decay: float = 0.0, embed: int = 32,
                 widths: tuple = (64, 128, 1024), kernels: tuple = (3, 5, 7),
                 early_stopping: bool = False, patience: int = 20, validation_fraction: float = 0.0,
                 calibrate: bool = True, random_state: int = 0, device: str = "auto", progress: bool = True,
                 preprocess=None):
        self.epochs = epochs
        self.lr = lr
        self.lr_step = lr_step
        self.lr_gamma = lr_gamma
        self.batch_size = batch_size
        self.weight_decay = weight_decay
        self.embed = embed
        self.widths = widths
        self.kernels = kernels
        self.early_stopping = early_stopping
        self.patience = patience
        self.validation_fraction = validation_fraction
        self.calibrate = calibrate
        self.random_state = random_state
        self.device = device
        self.progress = progress
        self.preprocess = preprocess

    @classmethod
    def quick(cls, **kw) -> "CNNSegmentor":
        """A small, fast configuration for tests and examples: the paper's layer structure
        with narrower convolutions (16, 32, 64) and 8 epochs."""
        params = dict(epochs=8, lr_step=4, batch_size=64, embed=16, widths=(16, 32, 64), progress=False)
        params.update(kw)
        return cls(**params)

    # ------------------------------------------------------------------ training
    def fit(self, X, y, *, X_val=None, y_val=None):
        X = check_windows(X)
        y = check_labels(y, X.shape[0])
        self.classes_ = np.unique(y)
        self.n_samples_, self.n_channels_ = X.shape[1], X.shape[2]
        idx = np.searchsorted(self.classes_, y)
        rng = np.random.default_rng(self.random_state)
        if X_val is None and self.validation_fraction > 0:
            perm = rng.permutation(X.shape[0])
            n_val = max(1, int(round(self.validation_fraction * X.shape[0])))
            val, tr = perm[:n_val], perm[n_val:]
            X_val, idx_val, X, idx = X[val], idx[val], X[tr], idx[tr]
        elif X_val is not None:
            X_val = check_windows(X_val, name="X_val")
            check_shape_matches(self, X_val)
            y_val = np.asarray(y_val)
            known = np.isin(y_val, self.classes_)
            X_val, idx_val = X_val[known], np.searchsorted(self.classes_, y_val[known])
        else:
            idx_val = None
        # channel standardisation, learned on the training windows
        self.mean_ = X.mean(axis=(0, 1))
        self.scale_ = X.std(axis=(0, 1)) + 1e-8
        dev = _device(self.device)
        with _deterministic():
            # the initialisation's draws stay local: the CPU generator is forked and seeded
            # alone (torch.manual_seed would also reseed every GPU's global generator)
            with torch.random.fork_rng(devices=[]):
                torch.default_generator.manual_seed(int(self.random_state))
                net = CNNNet(self.n_channels_, self.classes_.size, embed=self.embed, widths=tuple(self.widths),
                             kernels=tuple(self.kernels)).to(dev)
            opt = torch.optim.Adam(net.parameters(), lr=self.lr, weight_decay=self.weight_decay)
            sched = torch.optim.lr_scheduler.StepLR(opt, step_size=self.lr_step, gamma=self.lr_gamma)
            loss_fn = nn.CrossEntropyLoss()
            Xt = self._tensor(X).to(dev)
            yt = torch.as_tensor(idx, dtype=torch.long, device=dev)
            Xv = None if X_val is None else self._tensor(X_val).to(dev)
            yv = None if X_val is None else torch.as_tensor(idx_val, dtype=torch.long, device=dev)
            gen = torch.Generator().manual_seed(self.random_state)
            history = []
            best = (np.inf, None, -1)
            from tqdm.auto import tqdm

            bar = tqdm(range(self.epochs), desc="training CNN", disable=not self.progress)
            for epoch in bar:
                net.train()
                perm = torch.randperm(Xt.shape[0], generator=gen).to(dev)
                total = 0.0
                for lo in range(0, Xt.shape[0], self.batch_size):
                    b = perm[lo:lo + self.batch_size]
                    if b.numel() < 2:  # batch norm needs two samples
                        continue
                    opt.zero_grad()
                    loss = loss_fn(net(Xt[b]), yt[b])
                    loss.backward()
                    opt.step()
                    total += float(loss.detach()) * b.numel()
                sched.step()
                rec = {"epoch": epoch + 1, "train_loss": total / Xt.shape[0]}
                if Xv is not None and Xv.shape[0]:
                    net.eval()
                    with torch.no_grad():
                        lv = self._logits(net, Xv)
                        rec["val_loss"] = float(loss_fn(lv, yv))
                        rec["val_acc"] = float((lv.argmax(1) == yv).float().mean())
                    if rec["val_loss"] < best[0]:
                        best = (rec["val_loss"], copy.deepcopy(net.state_dict()), epoch)
                    bar.set_postfix(val_loss=f"{rec['val_loss']:.3f}", val_acc=f"{rec['val_acc']:.2f}")
                history.append(rec)
                if self.early_stopping and Xv is not None and epoch - best[2] >= self.patience:
                    break
            if self.early_stopping and best[1] is not None:
                net.load_state_dict(best[1])
        net.eval()
        self.net_ = net.cpu()
        self.history_ = history
        self.temperature_ = 1.0
        self.calibration_ = {}
        if Xv is not None and Xv.shape[0] and self.calibrate:
            logits = self._predict_logits(X_val)
            p_before = _softmax(logits)
            self.temperature_ = fit_temperature(logits, idx_val)
            p_after = _softmax(logits / self.temperature_)
            self.calibration_ = {"temperature": self.temperature_,
                                 "ece_before": expected_calibration_error(p_before, idx_val),
                                 "ece_after": expected_calibration_error(p_after, idx_val),
                                 "n_val": int(idx_val.size)}
        return self

    def _tensor(self, X) -> torch.Tensor:
        Z = (X - self.mean_) / self.scale_
        return torch.as_tensor(np.ascontiguousarray(Z.transpose(0, 2, 1)), dtype=torch.float32)

    def _logits(self, net, Xt, batch=4096):
        return torch.cat([net(Xt[i:i + batch]) for i in range(0, Xt.shape[0], batch)])

    def _predict_logits(self, X) -> np.ndarray:
        with torch.no_grad():
            return self._logits(self.net_, self._tensor(X)).numpy().astype(float)

    # ------------------------------------------------------------------ prediction
    def predict_proba(self, X) -> np.ndarray:
        """Calibrated class probabilities, shape (n_windows, n_classes), rows summing to 1."""
        check_fitted(self, "net_")
        X = check_windows(X)
        check_shape_matches(self, X)
        return _softmax(self._predict_logits(X) / self.temperature_)

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]

    @property
    def n_parameters_(self) -> int:
        check_fitted(self, "net_")
        return int(sum(p.numel() for p in self.net_.parameters()))

    # ------------------------------------------------------------------ persistence
    def save(self, path) -> Path:
        """A torch file holding the state dict and plain metadata (loadable with
        ``weights_only=True``: no code runs on load)."""
        check_fitted(self, "net_")
        path = Path(path)
        params = {k: (list(v) if isinstance(v, tuple) else v)
                  for k, v in self.get_params().items() if k != "preprocess"}
        import json

        plain = lambda d: json.loads(json.dumps(d, default=float))  # numpy scalars -> Python types
        torch.save({"state_dict": self.net_.state_dict(),
                    "meta": plain({"kind": "cnn", "classes": self.classes_.tolist(), "n_samples": self.n_samples_,
                             "n_channels": self.n_channels_, "params": params,
                             "preprocess": self.preprocess, "mean": self.mean_.tolist(),
                             "scale": self.scale_.tolist(), "temperature": self.temperature_,
                             "calibration": self.calibration_, "versions": versions()})}, path)
        return path

    @classmethod
    def load(cls, path, *, n_samples=None, n_channels=None) -> "CNNSegmentor":
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such model file")
        blob = torch.load(path, map_location="cpu", weights_only=True)
        meta = blob["meta"]
        check_meta(meta, path, expect_kind="cnn", n_samples=n_samples, n_channels=n_channels)
        params = dict(meta["params"])
        if "seed" in params:            # models saved before the parameter was renamed
            params["random_state"] = params.pop("seed")
        est = cls(**params, preprocess=meta["preprocess"])
        est.classes_ = np.asarray(meta["classes"])
        est.n_samples_, est.n_channels_ = meta["n_samples"], meta["n_channels"]
        est.mean_, est.scale_ = np.asarray(meta["mean"]), np.asarray(meta["scale"])
        est.temperature_ = meta["temperature"]
        est.calibration_ = meta["calibration"]
        net = CNNNet(est.n_channels_, est.classes_.size, embed=est.embed, widths=tuple(est.widths),
                     kernels=tuple(est.kernels))
        net.load_state_dict(blob["state_dict"])
        est.net_ = net.eval()
        est.history_ = []
        est.meta_ = meta
        return est


def _softmax(z):
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


class _deterministic:
    """Deterministic kernels for the duration of training (restored afterwards)."""

    def __enter__(self):
        self._prev = torch.are_deterministic_algorithms_enabled()
        torch.use_deterministic_algorithms(True, warn_only=True)
        return self

    def __exit__(self, *exc):
        torch.use_deterministic_algorithms(self._prev)
        return False
