"""The README and docs/ link only what a clone has: every relative link resolves inside it.

A link to a page on the web is fine; a link to a file beside the repository
(or to an absolute path) is not: a user's clone does not have it. Anchors
(``page.md#section``) must name a heading of that page.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / 'README.md', *sorted((ROOT / 'docs').rglob('*.md')),
         *sorted((ROOT / 'src').glob('*/*/*/README.md'))]
# [text](target) and ![alt](target); the target ends at whitespace or ')'.
LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)\)')


def _anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to '-'."""
    text = re.sub(r'[`*_]', '', heading.strip().lower())
    return re.sub(r'[^\w\- ]', '', text).replace(' ', '-')


def _anchors(page: Path) -> set[str]:
    lines = page.read_text(encoding='utf-8').splitlines()
    return {_anchor(line.lstrip('#')) for line in lines if re.match(r'#{1,6} ', line)}


def _links(page: Path):
    in_code = False
    for number, line in enumerate(page.read_text(encoding='utf-8').splitlines(), 1):
        if line.lstrip().startswith('```'):
            in_code = not in_code
        if not in_code:
            for target in LINK.findall(line):
                yield number, target


def test_the_pages_exist():
    assert ROOT / 'docs' / 'design.md' in PAGES and len(PAGES) > 5


def test_every_relative_link_resolves_inside_the_repository():
    bad = []
    for page in PAGES:
        for number, target in _links(page):
            if re.match(r'[a-z]+://|mailto:', target):
                continue
            path, _, anchor = target.partition('#')
            resolved = (page.parent / path).resolve() if path else page
            where = f'{page.relative_to(ROOT)}:{number}: {target}'
            if ROOT not in resolved.parents and resolved != ROOT:
                bad.append(f'{where} (outside the repository)')
            elif not resolved.exists():
                bad.append(f'{where} (no such file)')
            elif anchor and resolved.suffix == '.md' and anchor not in _anchors(resolved):
                bad.append(f'{where} (no such heading)')
    assert bad == [], '\n'.join(bad)
