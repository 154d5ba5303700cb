"""Everything written for people: figures (one plotting module, matplotlib) and the files of every
job (SPEC.md, REPORT.md, CERTIFICATE.md, CSV, JSON, and report.html: every job's one-page
report), each written atomically.
"""

from .._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "plotting": ['Trace', 'plot_six_panel', 'plot_sweep', 'plot_floor_acceleration', 'plot_objective_vs_load',
                 'plot_controller_traces', 'plot_cost_ratios', 'plot_certificate', 'plot_static_strokes',
                 'plot_pareto'],
    "scenario": ['write_scenario_run', 'render_scenario_report'],
    "html": ['write_html_report', 'render_html_report', 'HtmlReportError'],
    "interactive": ['figure_to_plotly', 'embed_in_png', 'read_from_png'],
    "design": ['write_design', 'render_spec'],
    "compare": ['write_comparison', 'render_comparison'],
    "placement": ['write_placement', 'render_placement'],
    "reproduce": ['write_reproduction', 'render_report'],
    "certificate": ['write_certificate', 'render_certificate'],
    "static": ['write_static', 'render_static'],
})
