"""Contact-level verification cases with analytic answers (Chung & Ooi 2011 and textbook)."""
