"""The features of one diagnosis: a log and its replays as means over 2 % bins of each cycle,
scaled per channel, split into train and held-out cycles (diagnose.py's method, steps 2-3)."""
from __future__ import annotations

import math

import numpy as np

from . import run_folder as D
from .effects import Setup, Simulator

RESOLUTION_FLOOR = 0.005
TRAIN_FRACTION = 0.6
MAX_CYCLES = 8
KINDS = ("angle", "pressure", "flow", "fibers", "power", "force")
# The fits search on the train cycles' mean cycle in 10 % phase bins (BinnedRunGap.fit_resid), not
# on every (cycle, 2 % bin): valve switching and fiber recruitment make the per-cycle residual
# jump with the smallest parameter change (a knee friction 1 % off its truth left 31 % of the
# nominal's train RSS, 30 % off 35 %: flat but for a needle at the truth), so a search on it
# picks a point of a plateau; the mean cycle's coarse profile grows steadily with the parameter
# error (1 %: 365, 10 %: 850-1060, 50 %: 1700; nominal 9660, truth 1.3). Scores are unchanged.
FIT_PHASE_BINS = 10


class BinnedRunGap:
    """Everything fixed for one diagnosis: the log's features, scales, the simulator."""

    def __init__(self, log: D.RobotLog, nominal_model=None, max_cycles: int = MAX_CYCLES):
        import mckibben_biped.gaits as gaits
        self.log = log
        # the nominal replay's inverse dynamics (inverse_dynamics.reference_residuals), filled by the
        # first diagnosis on this log and shared by its localisation, stance and candidate checks
        self.id_ref_cache = {}
        self.cycle = gaits.load_gait(log.cfg.gait, **log.cfg.gait_options())
        # whole cycles of the log; of a run that fell, those before the collapse (run_folder.FALL_MARGIN_S)
        self.max_cycles = int(max_cycles)
        self.n_cycles = max(1, min(log.usable_cycles, int(max_cycles)))
        # fewer than MIN_CYCLES (a run that fell early): no held-out cycles, nothing can be ranked
        self.short = self.n_cycles < D.MIN_CYCLES
        self.n_train = self.n_cycles if self.short else \
            max(2, min(self.n_cycles - 1, int(round(TRAIN_FRACTION * self.n_cycles))))
        self.duration = self.n_cycles * log.period_s
        self.chans = D.channels(log)
        self.Y, cnt = D.binned(log.cols, self.chans, log, self.n_cycles)
        nwin = int(round(self.duration / log.dt))
        self.sigma = np.array([D.noise_sigma(D.channel_values(log.cols, c, log)[:nwin]) for c in self.chans])
        n_bin = float(np.median(cnt))
        self.sigma_bin = self.sigma / math.sqrt(max(n_bin, 1.0))
        flat = self.Y.reshape(-1, len(self.chans))
        spread = np.percentile(flat, 99, axis=0) - np.percentile(flat, 1, axis=0)
        spread[spread <= 0] = 1.0
        self.scale = np.sqrt(self.sigma_bin ** 2 + (RESOLUTION_FLOOR * spread) ** 2)
        self.kind = np.array([c.kind for c in self.chans])
        self.joint = np.array([c.joint or "ground" for c in self.chans])
        self.sim = Simulator(nominal_model, log.cfg, self.cycle, self.duration)
        self.cache = {}

    # -------------------------------------------------------------- simulation -> features
    def features(self, setup: Setup, part: str = "all"):
        """(Y, RunResult, columns) of one replay. part = "train": the replay stops after the train
        cycles (the screen and the fits score nothing else: 60 % of the simulation cost), and Y
        holds those cycles only. A full replay already simulated serves a train request too."""
        key = (setup.edits, tuple(sorted(setup.cfg.items())), setup.supply_scale)
        if (key, "all") in self.cache:
            Y, res, cols = self.cache[key, "all"]
            return (Y[: self.n_train], res, cols) if part == "train" else (Y, res, cols)
        if (key, part) in self.cache:
            return self.cache[key, part]
        nc = self.n_train if part == "train" else self.n_cycles
        dur = nc * self.log.period_s
        res, cols = self.sim.run(setup, dur if part == "train" else None)
        n = int(round(dur / self.log.dt))
        if cols["time_s"].size < n:   # fell: hold the last sample, the gap shows it
            pad = n - cols["time_s"].size
            cols = {k: (np.arange(n) * self.log.dt if k == "time_s" else np.pad(v, (0, pad), mode="edge"))
                    for k, v in cols.items()}
        Y, _ = D.binned(cols, self.chans, self.log, nc)
        out = (Y, res, cols)
        self.cache[key, part] = out
        return out

    def resid(self, Y, part=None):
        if part == "train":
            return (self.Y[: self.n_train] - Y[: self.n_train]) / self.scale
        r = (self.Y - Y) / self.scale
        if part == "heldout":
            return r[self.n_train:]
        return r

    def rss(self, Y, part):
        return float(np.sum(self.resid(Y, part) ** 2))

    def fit_resid(self, Y):
        """The fits' objective: log minus replay of the train cycles' mean cycle, averaged over
        FIT_PHASE_BINS phase bins, in units of the channel scales (FIT_PHASE_BINS above)."""
        w = D.N_BINS // FIT_PHASE_BINS
        d = self.Y[: self.n_train].mean(axis=0) - Y[: self.n_train].mean(axis=0)
        return (d[: w * FIT_PHASE_BINS].reshape(FIT_PHASE_BINS, w, -1).mean(axis=1) / self.scale).ravel()

    def rms_gap(self, rss: float, n_bins: int) -> float:
        """The gap an RSS stands for: its RMS per (cycle, bin) pair and channel, in units of the
        channel scales. n_bins: the (cycle, bin) pairs the RSS sums over."""
        return math.sqrt(rss / (n_bins * len(self.chans)))

    def floor_rss(self, part):
        n = self.n_train if part == "train" else self.n_cycles - self.n_train
        return float(n * D.N_BINS * np.sum((self.sigma_bin / self.scale) ** 2))

    # -------------------------------------------------------------- physical gaps
    def angle_gap(self, Y, part="heldout"):
        sl = slice(self.n_train, None) if part == "heldout" else slice(0, self.n_train)
        Y = Y[: self.n_cycles]
        m = self.kind == "angle"
        return float(np.sqrt(np.mean((self.Y[sl][..., m] - Y[sl][..., m]) ** 2)))

    def angle_floor(self):
        return float(np.sqrt(np.mean(self.sigma_bin[self.kind == "angle"] ** 2)))

    def energy(self, Y, part="heldout"):
        """Supply energy (J) of the held-out cycles from the binned per-joint supply power."""
        sl = slice(self.n_train, None) if part == "heldout" else slice(0, None)
        m = self.kind == "power"
        return float(np.sum(Y[sl][..., m]) * self.log.period_s / D.N_BINS)

    def energy_floor(self, part="heldout"):
        n = (self.n_cycles - self.n_train if part == "heldout" else self.n_cycles) * self.log.period_s / self.log.dt
        m = self.kind == "power"
        return float(math.sqrt(np.sum(self.sigma[m] ** 2) * n) * self.log.dt)
