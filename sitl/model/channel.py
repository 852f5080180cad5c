"""Air-ground channel and transmission rules (docs/model.md sections 5 and 6).

Pure numpy functions over arrays of any shape, plus `ChannelModel`, which binds
a scenario's constants. Gains are linear power gains (|h|^2), powers in watts.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import j0

from scenarios.schema import Channel, Fading
from sitl.model.arrays import FloatArray

SPEED_OF_LIGHT_M_S = 299_792_458.0


REL_TOL = 1e-9
"""Relative slack of the comparisons that the equations make exact ("reaches", whole units)."""


def los_probability(elevation_deg: ArrayLike, a: float, b: float) -> FloatArray:
    """Al-Hourani LoS probability, thesis eq. 2: 1 / (1 + a exp(-b (theta - a)))."""
    theta = np.asarray(elevation_deg, dtype=np.float64)
    return 1.0 / (1.0 + a * np.exp(-b * (theta - a)))


def elevation_deg(horizontal_m: ArrayLike, height_m: ArrayLike) -> FloatArray:
    return np.degrees(np.arctan2(np.asarray(height_m, float), np.asarray(horizontal_m, float)))


def path_loss_db(
    distance_m: ArrayLike,
    p_los: ArrayLike,
    carrier_hz: float,
    eta_los_db: float,
    eta_nlos_db: float,
) -> FloatArray:
    """Mean path loss: free space at distance d plus the LoS/NLoS excess, averaged by P_LoS."""
    d = np.asarray(distance_m, dtype=np.float64)
    p = np.asarray(p_los, dtype=np.float64)
    fspl = 20.0 * np.log10(4.0 * np.pi * carrier_hz * d / SPEED_OF_LIGHT_M_S)
    return fspl + p * eta_los_db + (1.0 - p) * eta_nlos_db


def noise_power_w(noise_psd_dbm_hz: float, bandwidth_hz: float, noise_figure_db: float) -> float:
    """N0 over the band: -174 dBm/Hz + 10 log10(B) + NF, in watts."""
    dbm = noise_psd_dbm_hz + 10.0 * np.log10(bandwidth_hz) + noise_figure_db
    return float(10.0 ** ((dbm - 30.0) / 10.0))


def snr_threshold(modulation: ArrayLike, k1: float, k2: float, ber: float) -> FloatArray:
    """SNR a transmission at modulation phi needs: ln(k1/eps) (2^phi - 1) / k2."""
    phi = np.asarray(modulation, dtype=np.float64)
    return np.log(k1 / ber) * (2.0**phi - 1.0) / k2


def required_power_w(
    gain_est: ArrayLike,
    modulation: ArrayLike,
    noise_w: float,
    margin_lin: float,
    k1: float,
    k2: float,
    ber: float,
) -> FloatArray:
    """Thesis eq. 1 with noise and fade margin: M N0 ln(k1/eps)(2^phi-1) / (k2 |h_est|^2)."""
    g = np.asarray(gain_est, dtype=np.float64)
    return margin_lin * noise_w * snr_threshold(modulation, k1, k2, ber) / g


def doppler_hz(speed_m_s: ArrayLike, carrier_hz: float) -> FloatArray:
    return np.asarray(speed_m_s, dtype=np.float64) * carrier_hz / SPEED_OF_LIGHT_M_S


def ageing_correlation(speed_m_s: ArrayLike, carrier_hz: float, tau_s: float) -> FloatArray:
    """Jakes correlation rho = J0(2 pi f_D tau) between the estimate and the channel used."""
    return j0(2.0 * np.pi * doppler_hz(speed_m_s, carrier_hz) * tau_s)


def aged_gain(
    mean_gain: ArrayLike, fade_est: ArrayLike, rho: ArrayLike, w_re: ArrayLike, w_im: ArrayLike
) -> FloatArray:
    """|h_tx|^2 for h_tx = rho h_est + sqrt(1 - rho^2) w, w ~ CN(0, g).

    The estimate is h_est = sqrt(g X) (rotated to the real axis, which loses
    nothing since w is circularly symmetric); w_re, w_im are standard normals.
    """
    g = np.asarray(mean_gain, dtype=np.float64)
    r = np.asarray(rho, dtype=np.float64)
    s = np.sqrt(np.maximum(0.0, 1.0 - r * r) / 2.0)
    re = r * np.sqrt(np.asarray(fade_est, dtype=np.float64)) + s * np.asarray(w_re, float)
    im = s * np.asarray(w_im, float)
    return g * (re * re + im * im)


@dataclass(frozen=True)
class ChannelModel:
    """A scenario's channel constants with the derived quantities precomputed."""

    cfg: Channel

    @property
    def noise_w(self) -> float:
        c = self.cfg
        return noise_power_w(c.noise_psd_dbm_hz, c.bandwidth_hz, c.noise_figure_db)

    @property
    def margin_lin(self) -> float:
        return float(10.0 ** (self.cfg.fade_margin_db / 10.0))

    @property
    def rayleigh(self) -> bool:
        return self.cfg.fading is Fading.RAYLEIGH

    def mean_gain(self, horizontal_m: ArrayLike, height_m: ArrayLike) -> FloatArray:
        """g = 10^(-PL/10) for the given horizontal distance and height."""
        r = np.asarray(horizontal_m, dtype=np.float64)
        return self.mean_gain_sq(r * r, height_m)

    def mean_gain_sq(self, horizontal_sq_m2: ArrayLike, height_m: ArrayLike) -> FloatArray:
        """mean_gain from the squared horizontal distance, fused for the world's hot path:
        g = (c / 4 pi f)^2 / d^2 * 10^(-(eta_NLoS + P_LoS (eta_LoS - eta_NLoS)) / 10)."""
        c = self.cfg
        r2 = np.asarray(horizontal_sq_m2, dtype=np.float64)
        h = np.asarray(height_m, dtype=np.float64)
        theta = np.asarray(np.arctan2(h, np.sqrt(r2)))  # an ndarray even for scalars (out=)
        theta *= -c.los_b * 180.0 / np.pi
        theta += c.los_b * c.los_a
        p_los = np.exp(theta, out=theta)
        p_los *= c.los_a
        p_los += 1.0
        np.reciprocal(p_los, out=p_los)
        k = (SPEED_OF_LIGHT_M_S / (4.0 * np.pi * c.carrier_hz)) ** 2 * 10.0 ** (
            -c.eta_nlos_db / 10.0
        )
        p_los *= -np.log(10.0) / 10.0 * (c.eta_los_db - c.eta_nlos_db)
        g = np.exp(p_los, out=p_los)
        g *= k
        g /= r2 + h * h
        return g

    def snr_threshold(self, modulation: ArrayLike) -> FloatArray:
        c = self.cfg
        return snr_threshold(modulation, c.k1, c.k2, c.ber)

    def transmit_power_w(self, gain_est: ArrayLike, modulation: ArrayLike) -> FloatArray:
        """Power the sensor uses: the requirement from the estimate, capped at P_max."""
        c = self.cfg
        req = required_power_w(
            gain_est, modulation, self.noise_w, self.margin_lin, c.k1, c.k2, c.ber
        )
        return np.minimum(req, c.p_max_w)

    def succeeds(
        self, power_w: ArrayLike, gain_tx: ArrayLike, modulation: ArrayLike
    ) -> NDArray[np.bool_]:
        """The success rule: the SNR actually seen reaches the modulation's threshold
        (up to rounding: with no margin and a channel that did not change, it equals it)."""
        snr = np.asarray(power_w, dtype=np.float64) * np.asarray(gain_tx, float) / self.noise_w
        return snr >= self.snr_threshold(modulation) * (1.0 - REL_TOL)

    def rho(self, speed_m_s: ArrayLike) -> FloatArray:
        if not self.rayleigh:
            return np.ones_like(np.asarray(speed_m_s, dtype=np.float64))
        return ageing_correlation(speed_m_s, self.cfg.carrier_hz, self.cfg.tau_csi_s)

    def success_probability(
        self, gain_est: ArrayLike, mean_gain: ArrayLike, modulation: ArrayLike, speed_m_s: ArrayLike
    ) -> FloatArray:
        """P(success) of one transmission given the estimate, by the noncentral chi-square law.

        |h_tx|^2 / (g s^2 / 2), s^2 = 1 - rho^2, is noncentral chi-square with 2 degrees of
        freedom and non-centrality 2 rho^2 |h_est|^2 / (g s^2). Used by heuristics that pick
        speed by the channel-ageing curve; the world itself samples.
        """
        from scipy.stats import ncx2

        g_est = np.asarray(gain_est, dtype=np.float64)
        g = np.asarray(mean_gain, dtype=np.float64)
        p_tx = self.transmit_power_w(g_est, modulation)
        need = self.snr_threshold(modulation) * self.noise_w / p_tx  # |h_tx|^2 needed
        r = self.rho(speed_m_s)
        s2 = np.maximum(1.0 - r * r, 1e-12)
        scale = g * s2 / 2.0
        nc = 2.0 * r * r * g_est / (g * s2)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # boost's series near p = 0 or 1
            p = ncx2.sf(need / scale, 2.0, nc)
        exact = np.where(g_est >= need, 1.0, 0.0)  # rho == 1: the channel does not age
        return np.clip(np.where((s2 <= 1e-10) | ~np.isfinite(p), exact, p), 0.0, 1.0)

    def energy_units(self, power_w: ArrayLike, energy_unit_j: float) -> NDArray[np.int64]:
        """Battery units one transmission costs: ceil(P t_tx / unit), at least 1."""
        e = np.asarray(power_w, dtype=np.float64) * self.cfg.slot_s / energy_unit_j
        # relative slack: P t / unit that is a whole number up to rounding costs that number
        return np.maximum(1, np.ceil(e * (1.0 - REL_TOL))).astype(np.int64)
