"""The generated docs are what their sources say: docs/results.md renders docs/results.json
(tools/make_results.py), and every figure there names its command, commit and date."""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_results_md_is_rendered_from_results_json():
    run = subprocess.run([sys.executable, str(ROOT / 'tools' / 'make_results.py'), '--check'],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr


def test_every_figure_has_its_command_commit_and_date():
    data = json.loads((ROOT / 'docs' / 'results.json').read_text())
    assert len(data['figures']) >= 10
    for f in data['figures']:
        assert f['command'] and f['figure'], f['key']
        assert len(f['commit']) >= 7 and f['date'].startswith('20'), f['key']


def test_readme_is_a_short_guide():
    lines = (ROOT / 'README.md').read_text().splitlines()
    assert len(lines) < 150, len(lines)
