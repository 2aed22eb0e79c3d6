"""Output: the report drawn from a results document, and the files CI systems read. Computes nothing.

``report`` (the report folder: results.json, witnesses and the page, written together; a document read
back), ``render`` (the page's HTML), ``page`` (its model), ``findings``, ``formatting`` (numbers and
labels), ``report_figures`` and ``handover_figures`` (the figures, drawn from a document's data),
``figures`` (the drawing functions), ``ci`` (JUnit XML, annotations, summaries), ``atomic`` (atomic
writes). Nothing here imports :mod:`usv_verify.claims` or :mod:`usv_verify.analyses`: the document
(:mod:`usv_verify.claims.session`) holds everything the page shows.
"""
