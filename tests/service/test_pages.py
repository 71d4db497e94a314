"""The web page and the API docs are served from the package: every asset they name is local."""

from __future__ import annotations

import re
from html.parser import HTMLParser

from fastapi.testclient import TestClient

from seg2reg.service.core.options import MAX_LAYOUT_HEIGHT_M
from seg2reg.service.rest.pages import WEB_DIR
from seg2reg.service.runtime.image_formats import DEFAULT_FORMATS


class _Assets(HTMLParser):
    """The URLs of a page's scripts, style sheets, icons and images."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        named = dict(attrs)
        if tag in ("script", "img") and named.get("src"):
            self.urls.append(str(named["src"]))
        if tag == "link" and named.get("href"):
            self.urls.append(str(named["href"]))


def _assets(html: str) -> list[str]:
    parser = _Assets()
    parser.feed(html)
    return parser.urls


def test_the_docs_page_loads_swagger_ui_from_the_service(client: TestClient) -> None:
    page = client.get("/docs")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    urls = _assets(page.text) + re.findall(r"url: '([^']+)'", page.text)
    expected = {"/static/swagger-ui/swagger-ui-bundle.js", "/static/swagger-ui/swagger-ui.css", "/openapi.json"}
    assert expected <= set(urls)
    assert not re.search(r"https?://", page.text), "the docs page names a remote URL"
    for url in urls:
        assert client.get(url).status_code == 200, url
    assert client.get("/redoc").status_code == 404


def test_the_web_page_and_its_assets_are_local(client: TestClient) -> None:
    page = client.get("/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    urls = [url for url in _assets(page.text) if url != "data:,"]  # the empty inline favicon asks for nothing
    assert urls == ["/static/web/style.css", "/static/web/app.js"]
    for url in urls:
        assert client.get(url).status_code == 200, url
    for asset in WEB_DIR.iterdir():
        text = asset.read_text().replace("http://www.w3.org/2000/svg", "")  # a namespace name, never fetched
        assert not re.search(r"https?://", text), f"{asset.name} names a remote URL"


def test_the_pages_are_not_part_of_the_api_schema(client: TestClient) -> None:
    paths = set(client.get("/openapi.json").json()["paths"])
    assert paths == {"/layout", "/layout/export", "/healthz", "/readyz"}


def test_the_file_picker_offers_the_formats_the_service_takes_and_its_ceiling_field_its_bound() -> None:
    html = (WEB_DIR / "index.html").read_text()
    accept = re.search(r'id="file"[^>]* accept="([^"]+)"', html).group(1).split(",")
    offered = {kind.split("/")[1].upper() for kind in accept if "/" in kind} - {"HEIC"}
    assert offered == set(DEFAULT_FORMATS), offered  # HEIF as image/heif (and image/heic, .heic, .heif)
    ceiling = re.search(r'id="ceiling-height"[^>]* max="([^"]+)"', html).group(1)
    assert float(ceiling) == MAX_LAYOUT_HEIGHT_M  # the editor's cap is the server's
