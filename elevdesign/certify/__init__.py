"""Certificates over the load envelope: LMIs (cvxpy + Clarabel) for stability, H-infinity and H2,
the closed loops they certify, robust state-feedback synthesis, the sampled-data certificates of
the loop as simulated (linear, saturated: global and regional), and the certify job.
"""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "job": ['CertifyReport', 'run_certify'],
    "lmi": ['AffineSystem', 'Certificate', 'hinf_certificate', 'h2_certificate', 'stability_certificate'],
    "robust_gain": ['RobustGain', 'synthesize_robust_gain'],
    "robust_loop": ['LinearController', 'controller_for', 'true_norms'],
    "regional": ['regional_certificate', 'regional_certificates'],
    "regional_truth": ['RegionalTruth', 'regional_truth'],
    "sampled": ['SampledSystem', 'sampled_certificate', 'sampled_certificates'],
    "sampled_loop": ['sampled_system', 'sampled_true_norms'],
})
