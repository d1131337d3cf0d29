//! The two things nudge reads from a certificate, from its DER without a
//! full X.509 parser (a few tag-length-value steps into `tbsCertificate`):
//! when it stops being valid (`validity.notAfter`), so that a server
//! starting with an expired certificate can say so before its first client
//! refuses the handshake; and the organisational units of its subject
//! (`OU=actor`), which name a client certificate's roles (`roles`).

use rustls::pki_types::CertificateDer;
use rustls::pki_types::pem::PemObject;

/// One DER element: its tag and its contents; `rest` what follows it.
struct Element<'a> {
    tag: u8,
    contents: &'a [u8],
    rest: &'a [u8],
}

fn element(bytes: &[u8]) -> Option<Element<'_>> {
    let (&tag, bytes) = bytes.split_first()?;
    let (&first, mut bytes) = bytes.split_first()?;
    let length = if first < 0x80 {
        usize::from(first)
    } else {
        let count = usize::from(first & 0x7f);
        if count == 0 || count > 4 || bytes.len() < count {
            return None;
        }
        let (length, rest) = bytes.split_at(count);
        bytes = rest;
        length
            .iter()
            .fold(0usize, |n, &b| (n << 8) | usize::from(b))
    };
    if bytes.len() < length {
        return None;
    }
    let (contents, rest) = bytes.split_at(length);
    Some(Element {
        tag,
        contents,
        rest,
    })
}

const SEQUENCE: u8 = 0x30;
const UTC_TIME: u8 = 0x17;
const GENERALIZED_TIME: u8 = 0x18;

/// The `index`th field of a DER certificate's `tbsCertificate`, counted
/// without its optional `[0] version`: 0 serialNumber, 1 signature,
/// 2 issuer, 3 validity, 4 subject.
fn tbs_field(der: &[u8], index: usize) -> Option<Element<'_>> {
    let certificate = element(der).filter(|e| e.tag == SEQUENCE)?;
    let tbs = element(certificate.contents).filter(|e| e.tag == SEQUENCE)?;
    let mut fields = tbs.contents;
    let mut counted = 0;
    loop {
        let field = element(fields)?;
        fields = field.rest;
        if field.tag == 0xa0 {
            continue;
        }
        if counted == index {
            return Some(field);
        }
        counted += 1;
    }
}

/// The `notAfter` of a DER certificate, in seconds since the Unix epoch.
pub fn not_after(der: &[u8]) -> Option<i64> {
    let validity = tbs_field(der, 3).filter(|e| e.tag == SEQUENCE)?;
    let not_before = element(validity.contents)?;
    let not_after = element(not_before.rest)?;
    time(not_after.tag, not_after.contents)
}

/// The DER of the `organizationalUnitName` attribute type (2.5.4.11).
const OU_OID: &[u8] = &[0x55, 0x04, 0x0b];
const SET: u8 = 0x31;
const OID: u8 = 0x06;
/// The string types an OU is written in (UTF8String, PrintableString,
/// IA5String).
const TEXT_TAGS: [u8; 3] = [0x0c, 0x13, 0x16];

/// The organisational units (`OU=`) of a DER certificate's subject, in
/// order; nothing for a certificate that cannot be read.
pub fn subject_units(der: &[u8]) -> Vec<String> {
    let mut units = Vec::new();
    let Some(subject) = tbs_field(der, 4).filter(|e| e.tag == SEQUENCE) else {
        return units;
    };
    // Name ::= SEQUENCE OF SET OF SEQUENCE { type OID, value ANY }
    let mut names = subject.contents;
    while let Some(set) = element(names) {
        names = set.rest;
        if set.tag != SET {
            break;
        }
        let mut attributes = set.contents;
        while let Some(attribute) = element(attributes) {
            attributes = attribute.rest;
            let Some(kind) = element(attribute.contents).filter(|e| e.tag == OID) else {
                continue;
            };
            if kind.contents != OU_OID {
                continue;
            }
            if let Some(value) = element(kind.rest).filter(|e| TEXT_TAGS.contains(&e.tag))
                && let Ok(text) = std::str::from_utf8(value.contents)
            {
                units.push(text.to_string());
            }
        }
    }
    units
}

/// A UTCTime (`YYMMDDHHMMSSZ`) or GeneralizedTime (`YYYYMMDDHHMMSSZ`), as
/// DER writes them, in seconds since the Unix epoch.
fn time(tag: u8, text: &[u8]) -> Option<i64> {
    let text = std::str::from_utf8(text).ok()?.strip_suffix('Z')?;
    let (year, rest) = match tag {
        UTC_TIME if text.len() == 12 => {
            let yy: i64 = text[..2].parse().ok()?;
            (if yy >= 50 { 1900 + yy } else { 2000 + yy }, &text[2..])
        }
        GENERALIZED_TIME if text.len() == 14 => (text[..4].parse().ok()?, &text[4..]),
        _ => return None,
    };
    let field = |at: usize| -> Option<i64> { rest.get(at..at + 2)?.parse().ok() };
    let (month, day) = (field(0)?, field(2)?);
    let (hour, minute, second) = (field(4)?, field(6)?, field(8)?);
    Some(days_from_civil(year, month, day) * 86_400 + hour * 3600 + minute * 60 + second)
}

/// Days since 1970-01-01 of a proleptic Gregorian date (Howard Hinnant's
/// `days_from_civil`).
fn days_from_civil(year: i64, month: i64, day: i64) -> i64 {
    let year = if month <= 2 { year - 1 } else { year };
    let era = year.div_euclid(400);
    let year_of_era = year - era * 400;
    let day_of_year = (153 * (month + if month > 2 { -3 } else { 9 }) + 2) / 5 + day - 1;
    let day_of_era = year_of_era * 365 + year_of_era / 4 - year_of_era / 100 + day_of_year;
    era * 146_097 + day_of_era - 719_468
}

/// The earliest `notAfter` among the certificates of a PEM chain, if any
/// can be read.
pub fn chain_not_after(pem: &[u8]) -> Option<i64> {
    CertificateDer::pem_slice_iter(pem)
        .filter_map(Result::ok)
        .filter_map(|der| not_after(der.as_ref()))
        .min()
}

/// The UTC date of `seconds` since the epoch, as `YYYY-MM-DD`.
pub fn date(seconds: i64) -> String {
    let mut text = nudge_policy::checkpoint::rfc3339(seconds);
    text.truncate(10);
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn certificate(not_after: (i32, u8, u8)) -> String {
        let mut params = rcgen::CertificateParams::new(vec!["learner".to_string()]).unwrap();
        params.not_before = rcgen::date_time_ymd(2001, 2, 3);
        params.not_after = rcgen::date_time_ymd(not_after.0, not_after.1, not_after.2);
        let key = rcgen::KeyPair::generate().unwrap();
        params.self_signed(&key).unwrap().pem()
    }

    #[test]
    fn reads_the_not_after_of_utc_and_generalized_times() {
        // Before 2050 DER writes UTCTime, from 2050 on GeneralizedTime.
        for (date_ymd, text) in [
            ((2003, 4, 5), "2003-04-05"),
            ((2049, 12, 31), "2049-12-31"),
            ((2051, 1, 2), "2051-01-02"),
        ] {
            let pem = certificate(date_ymd);
            let seconds = chain_not_after(pem.as_bytes()).expect("a notAfter");
            assert_eq!(date(seconds), text);
        }
    }

    #[test]
    fn reads_the_subject_units_in_order() {
        let mut params = rcgen::CertificateParams::new(vec!["client".to_string()]).unwrap();
        params
            .distinguished_name
            .push(rcgen::DnType::CommonName, "nudge client");
        params
            .distinguished_name
            .push(rcgen::DnType::OrganizationalUnitName, "observer");
        let key = rcgen::KeyPair::generate().unwrap();
        let der = params.self_signed(&key).unwrap().der().to_vec();
        assert_eq!(subject_units(&der), ["observer"]);
        let plain = certificate((2040, 1, 1));
        let der = CertificateDer::from_pem_slice(plain.as_bytes()).unwrap();
        assert!(subject_units(der.as_ref()).is_empty());
        assert!(subject_units(&[0x30, 0x03, 0x02, 0x01]).is_empty());
    }

    #[test]
    fn anything_else_reads_as_no_date() {
        assert_eq!(chain_not_after(b"not a pem"), None);
        assert_eq!(not_after(&[0x30, 0x84, 0xff]), None);
        assert_eq!(not_after(&[]), None);
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(date(0), "1970-01-01");
    }
}
