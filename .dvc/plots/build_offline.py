"""Writes offline.html, the `dvc plots show` page with Vega, Vega-Lite and Vega-Embed inlined.

DVC's own page loads the three libraries from a CDN, so plots stay blank without a network; the
config (`plots.html_template`) points DVC at this page instead. Rebuild after changing a version:

    cd .dvc/plots && npm pack vega@5.33.1 vega-lite@5.23.0 vega-embed@6.29.0 && python build_offline.py

The libraries are BSD-3-Clause (University of Washington Interactive Data Lab); LICENSES.txt holds
their licence text.
"""

import tarfile
from pathlib import Path

HERE = Path(__file__).parent
PACKAGES = (("vega-5.33.1.tgz", "package/build/vega.min.js"), ("vega-lite-5.23.0.tgz", "package/build/vega-lite.min.js"),
            ("vega-embed-6.29.0.tgz", "package/build/vega-embed.min.js"))


def script(tgz: str, member: str) -> str:
    with tarfile.open(HERE / tgz) as t:
        code = t.extractfile(member).read().decode("utf-8")
    assert "</script" not in code.lower(), f"{member} would end its <script> element early"
    return f"<!-- {tgz[:-4]} ({member.rsplit('/', 1)[-1]}, BSD-3-Clause) -->\n<script>{code}</script>"


PAGE = """<!DOCTYPE html>
<html>
<head>
    <meta charset="utf-8">
    {refresh_tag}
    <title>DVC Plot (offline)</title>
    SCRIPTS
    <style>
        table {
            border-spacing: 15px;
        }
    </style>
</head>
<body>
    {plot_divs}
</body>
</html>
"""

if __name__ == "__main__":
    scripts = "\n".join(script(t, m) for t, m in PACKAGES)
    (HERE / "offline.html").write_text(PAGE.replace("SCRIPTS", scripts), encoding="utf-8")
