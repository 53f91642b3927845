"""rom.articles: virtual test articles (synthetic stand-ins for the papers' parts)."""
