"""What reaches a reader outside the checkout: the static site (:mod:`.book`, its pages
:mod:`.book_pages` and templates ``book_templates/``; ``mva-tutorial book``) and the
notebooks copied out of a checkout or a wheel (:mod:`.notebook_files`,
``mva-tutorial notebooks``).
"""
