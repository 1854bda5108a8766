"""Rendering of the project's self-contained HTML pages: one base template (templates/page.html.j2:
style, the inlined plotly library, copy buttons) that the flight review and the study report extend.
No ROS import.
"""

from pathlib import Path

BASE_TEMPLATES = Path(__file__).parent / 'templates'


def render_page(template_dir, template, context, filters=None):
    """`template` (in `template_dir`, extending page.html.j2) rendered with `context`: autoescaped, every
    name it uses defined (a missing one is an error, not an empty cell). `context` values that are
    markupsafe.Markup (plotly divs) go in unescaped."""
    import jinja2
    import plotly.offline
    from markupsafe import Markup
    env = jinja2.Environment(loader=jinja2.FileSystemLoader([str(template_dir), str(BASE_TEMPLATES)]),
                             autoescape=True, undefined=jinja2.StrictUndefined, trim_blocks=True,
                             lstrip_blocks=True)
    env.filters.update(filters or {})
    return env.get_template(template).render(**context, plotly_js=Markup(plotly.offline.get_plotlyjs()))


def plotly_div(fig):
    """A plotly figure as an HTML div for a page (the library is in the page's head once)."""
    from markupsafe import Markup
    return Markup(fig.to_html(full_html=False, include_plotlyjs=False,
                              config={'displaylogo': False, 'responsive': True}))
