"""The predictor's configuration (``config/predictor.yaml``): importable without torch, so that the
CLI and the observation code read it cheaply.

Two models, as the paper: one for vehicles, one for pedestrians, each with its own section.
"""

from __future__ import annotations

from dataclasses import dataclass

from gp3_ros.core.config import load_config, param, section
from gp3_ros.core.errors import ConfigError
from gp3_ros.prediction.baselines import KinematicBaselineConfig

CLASS_BY_NAME = {"vehicle": 0, "pedestrian": 1}


@dataclass
class ModelConfig:
    """The network (paper Table "Trajectory Prediction Module Architecture" by default)."""

    history: int = param(8, "observed steps including now (8 x 0.4 s = 3.2 s)", lo=2, hi=50)
    horizon: int = param(7, "predicted steps (7 x 0.4 s = 2.8 s)", lo=1, hi=50)
    dt: float = param(0.4, "spacing of the history and prediction steps (s)", lo=0.01, hi=5.0)
    edge_radius: float = param(45.0, "edge added between two agents closer than this (m)",
                               lo=0.1, hi=500.0)
    edge_addition_filter: list[float] = param(
        [0.25, 0.5, 0.75, 1.0], "modulating filter: weight of a new edge over its first steps",
        lo=0.0, hi=1.0)
    edge_removal_filter: list[float] = param(
        [1.0, 0.0], "modulating filter: weight of a vanished edge over the steps after it left",
        lo=0.0, hi=1.0)
    neighbour_classes: list[str] = param(
        ["vehicle"], "agent classes that are neighbours; one edge type per class")
    max_neighbours: int = param(32, "neighbours kept per target in training windows (nearest now)",
                                lo=1, hi=1024)
    node_hidden: int = param(32, "node history encoder LSTM size", lo=1, hi=1024)
    edge_hidden: int = param(8, "edge encoder LSTM size", lo=1, hi=1024)
    attention_hidden: int = param(16, "additive attention size over edge types", lo=1, hi=1024)
    future_hidden: int = param(32, "future encoder bi-LSTM size (training only)", lo=1, hi=1024)
    latent_values: int = param(25, "values of the discrete latent z", lo=1, hi=256)
    pz_hidden: int = param(16, "hidden FC size of p(z|x) and q(z|x,y)", lo=1, hi=1024)
    decoder_hidden: int = param(128, "decoder LSTM size", lo=1, hi=2048)
    gmm_components: int = param(16, "GMM components per step over future velocities", lo=1, hi=64)
    heading_normalise: bool = param(True, "rotate each agent's inputs so its heading is +x")
    heading_min_speed: float = param(0.5, "below this speed the heading comes from the history "
                                     "displacement, or the world frame is kept (m/s)", lo=0.0,
                                     hi=20.0)
    pos_scale: float = param(20.0, "input positions are divided by this (m)", lo=1e-3, hi=1e4)
    vel_scale: float = param(10.0, "input/output velocities are divided by this (m/s)", lo=1e-3,
                             hi=1e3)
    acc_scale: float = param(5.0, "input accelerations are divided by this (m/s^2)", lo=1e-3,
                             hi=1e3)
    log_sigma_min: float = param(-4.0, "clamp of the GMM log std of velocity (log m/s)",
                                 lo=-20.0, hi=5.0)
    log_sigma_max: float = param(3.0, "clamp of the GMM log std of velocity (log m/s)",
                                 lo=-5.0, hi=20.0)
    component_estimate: str = param("mode", "trajectory of one z: 'mode' = per step the heaviest "
                                    "GMM component (Trajectron); 'mean' = the GMM mean",
                                    choices=["mode", "mean"])
    latent_estimate: str = param("expected", "most likely trajectory: 'most_likely' = that of "
                                 "the most likely z; 'expected' = p(z|x)-weighted average over "
                                 "the inference_modes most likely z (measured more accurate)",
                                 choices=["expected", "most_likely"])
    inference_modes: int = param(5, "modes (most likely z values) decoded in inference",
                                 lo=1, hi=256)
    cv_component: bool = param(False, "GMM component 0 of every step is constant velocity (its "
                               "velocity residual fixed at 0, weight and spread learned, "
                               "initially the heaviest): a learned blend with the constant-"
                               "velocity prior; false = none (checkpoints written before this "
                               "key)")

    def validate(self) -> None:
        for c in self.neighbour_classes:
            if c not in CLASS_BY_NAME:
                raise ConfigError(f"neighbour_classes entry {c!r} must be one of "
                                  f"{sorted(CLASS_BY_NAME)}")
        if not self.neighbour_classes:
            raise ConfigError("neighbour_classes = [] must name at least one class")
        if self.log_sigma_min >= self.log_sigma_max:
            raise ConfigError(f"log_sigma_min = {self.log_sigma_min} must be < log_sigma_max")
        if not self.edge_addition_filter or not self.edge_removal_filter:
            raise ConfigError("edge_addition_filter / edge_removal_filter must not be empty")


@dataclass
class TrainConfig:
    """Optimisation (paper: Adam, lr 1e-3 decaying x0.9999 per step to 1e-5)."""

    batch_size: int = param(64, "target agents per step (paper text: 64; its table says 16)",
                            lo=1, hi=65536)
    steps: int = param(20000, "optimiser steps (the CLI's --steps overrides)", lo=1, hi=10**8)
    lr: float = param(1e-3, "initial learning rate", lo=1e-8, hi=1.0)
    lr_decay: float = param(0.9999, "learning rate multiplied by this every step", lo=0.5, hi=1.0)
    lr_min: float = param(1e-5, "learning rate floor", lo=0.0, hi=1.0)
    grad_clip: float = param(1.0, "gradient norm clip", lo=0.0, hi=1e6)
    kl_weight_start: float = param(0.0, "KL weight at step 0 (KL annealing)", lo=0.0, hi=10.0)
    kl_weight_end: float = param(1.0, "KL weight after annealing", lo=0.0, hi=10.0)
    kl_anneal_center: int = param(1000, "step of the sigmoid KL-annealing midpoint", lo=0,
                                  hi=10**7)
    kl_anneal_width: float = param(200.0, "width (steps) of the KL-annealing sigmoid", lo=1.0,
                                   hi=1e7)
    kl_free_nats: float = param(0.07, "KL below this (nats) is not penalised", lo=0.0, hi=10.0)
    log_prob_max: float = param(6.0, "per-step log-likelihood clamp against variance collapse",
                                lo=-10.0, hi=100.0)
    l2_weight: float = param(1.0, "weight of an auxiliary L2 loss (m, summed over the horizon) "
                             "on the mixture mean of the decoded z; 0 = the pure ELBO", lo=0.0,
                             hi=100.0)
    gumbel_temperature: float = param(0.5, "Gumbel-softmax temperature of the q(z|x,y) sample",
                                      lo=0.01, hi=10.0)
    ema_decay: float = param(0.999, "exponential moving average of the weights (validated and "
                             "saved); 0 = off", lo=0.0, hi=0.999999)
    augment_rotation: bool = param(True, "rotate each training batch by a random angle")
    augment_scale: float = param(1.0, "scale each training window about its target by a "
                                 "log-uniform factor in [1/a, a] (distances and speeds); "
                                 "1 = off", lo=1.0, hi=4.0)
    augment_mirror: bool = param(False, "mirror each training window with probability 0.5")
    val_every: int = param(500, "validate (and keep the best) every this many steps", lo=1,
                           hi=10**7)
    checkpoint_every: int = param(500, "write the resumable checkpoint every this many steps",
                                  lo=1, hi=10**7)
    val_max_windows: int = param(3000, "validation windows used (a fixed random subset)", lo=1,
                                 hi=10**7)
    selection_metric: str = param("ade", "validation metric of the best checkpoint",
                                  choices=["ade", "fde", "nll", "min_ade_20"])


@dataclass
class ClassConfig:
    model: ModelConfig = section(ModelConfig, "network")
    train: TrainConfig = section(TrainConfig, "training")


@dataclass
class PedestrianModelConfig(ModelConfig):
    """Pedestrian defaults: 3 m edges as Trajectron++ on ETH/UCY, pedestrian-sized scales."""

    edge_radius: float = param(3.0, "edge added between two agents closer than this (m)",
                               lo=0.1, hi=500.0)
    neighbour_classes: list[str] = param(
        ["pedestrian"], "agent classes that are neighbours; one edge type per class")
    max_neighbours: int = param(16, "neighbours kept per target in training windows (nearest now)",
                                lo=1, hi=1024)
    heading_min_speed: float = param(0.2, "below this speed the heading comes from the history "
                                     "displacement, or the world frame is kept (m/s)", lo=0.0,
                                     hi=20.0)
    pos_scale: float = param(2.0, "input positions are divided by this (m)", lo=1e-3, hi=1e4)
    vel_scale: float = param(1.5, "input/output velocities are divided by this (m/s)", lo=1e-3,
                             hi=1e3)
    acc_scale: float = param(1.5, "input accelerations are divided by this (m/s^2)", lo=1e-3,
                             hi=1e3)


@dataclass
class PedestrianClassConfig(ClassConfig):
    model: PedestrianModelConfig = section(PedestrianModelConfig, "network")


@dataclass
class EvalConfig:
    samples: int = param(20, "samples for best-of-N minADE/minFDE", lo=1, hi=10000)
    seed: int = param(0, "seed of the sampling", lo=0, hi=2**31 - 1)
    batch_size: int = param(1024, "windows per evaluation batch", lo=1, hi=10**6)
    kde_samples: int = param(2000, "samples per window of the KDE NLL (Trajectron++: 2000); "
                             "0 = not computed", lo=0, hi=100000)


@dataclass
class InferenceConfig:
    vehicle_weights: str = param("models/predictor/vehicle.pt",
                                 "vehicle model (relative to the share dir, or absolute)")
    pedestrian_weights: str = param("models/predictor/pedestrian.pt",
                                    "pedestrian model (relative to the share dir, or absolute)")
    min_history: int = param(2, "agents with fewer valid past points get constant velocity",
                             lo=1, hi=50)
    decoder_precision: str = param("auto", "decoder recurrent product: 'fp32'; 'bf16' "
                                   "(bfloat16, AMX / AVX-512 bf16: measured ADE / FDE unchanged, "
                                   "docs/predictor.md); 'auto' = bf16 where the CPU has it",
                                   choices=["auto", "bf16", "fp32"])


@dataclass
class PredictorConfig:
    baseline: KinematicBaselineConfig = section(KinematicBaselineConfig,
                                                "constant-velocity / -acceleration baselines")
    vehicle: ClassConfig = section(ClassConfig, "vehicle model")
    pedestrian: PedestrianClassConfig = section(PedestrianClassConfig, "pedestrian model")
    eval: EvalConfig = section(EvalConfig, "evaluation")
    inference: InferenceConfig = section(InferenceConfig, "GraphPredictor")

    def for_class(self, name: str) -> ClassConfig:
        if name not in CLASS_BY_NAME:
            raise ConfigError(f"class = {name!r} must be one of {sorted(CLASS_BY_NAME)}")
        return getattr(self, name)


def load_predictor_config(path=None) -> PredictorConfig:
    """``config/predictor.yaml`` (or ``path``), validated."""
    return load_config(PredictorConfig, path, "predictor.yaml")

