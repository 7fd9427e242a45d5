"""The fleet: the table that accumulates one row per unit-session (:mod:`.table`), the
analytics across sessions and units (:mod:`.analytics`) and the page that shows them."""
