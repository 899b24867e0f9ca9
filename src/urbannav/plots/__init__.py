"""Figures of a run's result, each a function of the Dataset returning a matplotlib Figure
(``urbannav report`` builds its page from them; docs/report.md)::

    ds = urbannav.read_result("results/route")
    fig = urbannav.plots.error_map(ds)          # city plan view, path coloured by RMS / 3-sigma
    fig.savefig("map.png")

``error_map(ds, city)``, ``side_view(ds, city)``, ``error_vs_time(ds)``, ``nees(ds)``,
``sensors(ds)``, ``gnss(ds)`` / ``sky(ds, city)`` (GNSS from geometry), ``wind(ds)``; the city
defaults to the one rebuilt from the result's scenario (:func:`city_of`).
"""

from urbannav.plots.city import error_map, side_view
from urbannav.plots.common import city_of, horizontal_rms, scenario_of, vertical_rms
from urbannav.plots.timeseries import error_vs_time, gnss, nees, sensors, sky, wind

__all__ = [
    "city_of",
    "error_map",
    "error_vs_time",
    "gnss",
    "horizontal_rms",
    "nees",
    "scenario_of",
    "sensors",
    "side_view",
    "sky",
    "vertical_rms",
    "wind",
]
