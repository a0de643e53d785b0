"""surrogates: GP surrogates and reliability-based BO of the closing time.

Built by issue 4; empty so far.
"""
