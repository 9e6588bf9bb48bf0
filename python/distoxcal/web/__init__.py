"""The web workbench: every function of distoxcal in the browser, with the pictures.

``distoxcal ui`` serves it on 127.0.0.1 (a free port unless ``--port``) over the same store as
the command line, and prints a URL with a random token, as Jupyter does; requests without the
token, or with a ``Host`` header other than ``localhost`` or ``127.0.0.1``, are refused. The
pages are built on the JSON API of the same server (:mod:`~distoxcal.web.routes_store`,
:mod:`~distoxcal.web.routes_results`, :mod:`~distoxcal.web.routes_device`; its OpenAPI schema
is ``/openapi.json``), and draw with the Plotly.js of the installed ``plotly`` package, so no
page needs the internet.

>>> from distoxcal.web import create_app
>>> import tempfile, os
>>> app = create_app(os.path.join(tempfile.mkdtemp(), "s.sqlite"), token="0123456789abcdef")
>>> app.title
'distoxcal workbench'
"""

from distoxcal.web.app import create_app
from distoxcal.web.server import WorkbenchServer

__all__ = ["WorkbenchServer", "create_app"]
