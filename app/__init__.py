"""hierface's Qt application: three workspaces: the landmark editor, training and playback.

The application imports :mod:`hierface_core`; the core never imports this package.
Data lives in immutable core objects held by one :class:`app.session.Session`,
which swaps in new ones and emits snake_case signals the widgets connect to.
"""
