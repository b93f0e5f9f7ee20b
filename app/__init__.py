"""hierface's Qt application: the landmark editor (and later the training and playback workspaces).

The application imports :mod:`hierface_core`; the core never imports this package.
Data lives in immutable core objects held by one :class:`app.session.Session`,
which swaps in new ones and emits snake_case signals the widgets connect to.
"""

APP_NAME = "hierface"
ORGANISATION = "hierface"
