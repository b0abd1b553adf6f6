"""Input normalisation and rule extraction: z-score, subtractive clustering, FCM (eq 1-6)."""

from .fcm import FCMResult, fuzzy_c_means
from .grade import fcm_grades, fcm_membership
from .subtractive import cluster_potentials, subtractive_clustering
from .zscore import ZScore

__all__ = [
    "FCMResult",
    "ZScore",
    "cluster_potentials",
    "fcm_grades",
    "fcm_membership",
    "fuzzy_c_means",
    "subtractive_clustering",
]
