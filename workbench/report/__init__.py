"""The run report: one self-contained HTML file that leads with the results.

Order of the page: a summary (what ran, on what input, how long; the filter's scores and the
map against the ground truth when the truth is on disk), then the key figures and an
interactive 3D view of the survey cloud and of the map (plotly, inlined once, works offline),
then the details of every step (all figures, results tables) with the configuration, the
outputs and the manifests collapsed. Images are PNG data URIs; every output in the manifests
is linked by its path relative to the report.

Scores come from `workbench.metrics` (the one reading scorer and the one map scorer): this
package only calls them. Renders of clouds use every point, so their legend counts are those of
`workbench render`; a render that `workbench render` already wrote into the run (recorded in
its manifest, hash checked) is embedded as it is.

One job a module: `formatting` (numbers and tables for people), `sections` (the run's
sections, loaded once), `figures`, `scores` (calls into the one scorer), `summary`, `interactive`
(plotly 3D), `details`, `page` (the HTML file, `write_report`).
"""

from __future__ import annotations

from workbench.report.interactive import PLOTLY_CONFIG
from workbench.report.page import CSS, write_report

__all__ = ["CSS", "PLOTLY_CONFIG", "write_report"]
