"""Long exact kappa coefficients are shown rounded (and marked so) in statements; short ones exactly."""
from fractions import Fraction

from certify.model.claims import derive_claims
from certify.model.readable import kappa_text, readable_polynomial

LONG = ("235591*eta1**2/50000 - 4360736557776861341523*eta1/294663748317184000000 + eta2 "
        "- 3039506443728839165669810928718020531/347306898289331026367478759424000000")


def test_long_coefficients_are_rounded_to_their_values():
    shown, rounded = readable_polynomial(LONG)
    assert rounded
    terms = shown.replace(" - ", " + -").split(" + ")
    assert terms[0] == f"{235591 / 50000:.6g}*eta1**2"
    assert terms[1] == f"-{float(Fraction(4360736557776861341523, 294663748317184000000)):.6g}*eta1"
    assert terms[2] == "eta2"  # a unit coefficient stays implicit
    assert float(terms[3]) == float(f"{-float(Fraction(3039506443728839165669810928718020531, 347306898289331026367478759424000000)):.6g}")
    assert kappa_text(LONG).startswith("~ 4.71182*eta1**2") and "exact in the certificate's kappa.expression" in kappa_text(LONG)


def test_short_or_non_polynomial_text_is_kept_exactly():
    assert readable_polynomial("x1**2/2 + 3*x2") == ("x1**2/2 + 3*x2", False)
    assert kappa_text("x1**2/2 + 3*x2") == "= x1**2/2 + 3*x2"
    for text in ("max(0, 123456789012*eta1)", "123456789012*sin(eta1)", "gamma*1234567890123*eta1"):
        assert readable_polynomial(text) == (text, False)


def test_a_claim_with_a_long_kappa_shows_the_rounded_form():
    data = {"verdict": "certified", "condition": "positive-feedback", "method": "sos-positive-feedback",
            "kappa": {"kind": "polynomial", "expression": LONG}, "eta_e": [0.1, 0.2], "mu_e": 1.0,
            "region": {"kind": "global"}}
    statement = derive_claims(data)[0]["statement"]
    assert "mu = kappa(eta) ~ 4.71182*eta1**2" in statement and "4360736557776861341523" not in statement
