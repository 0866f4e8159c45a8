"""
package.xml against the package_format3 schema of REP 149.

ament_xmllint (``test_xmllint`` below, the check ament_lint_auto runs) calls the ``xmllint``
binary of libxml2-utils with the schema that package.xml's ``<?xml-model?>`` names,
http://download.ros.org/schema/package_format3.xsd. Where that binary or ament_xmllint is not
installed (no apt ROS, as on this project's CI) the same validation runs here through lxml, on
the same libxml2, against a vendored copy of the schema: ``test/data/schema/package_format3.xsd``
and the ``package_common.xsd`` it includes, byte for byte ``xsd/`` of ros-infrastructure/rep at
commit 11ca24a41f31480dfb9562ba99f2a5b93d3ebda5 (REP 149's reference [11]; placed in the public
domain with the REP).
"""

from pathlib import Path
import shutil

from lxml import etree
import pytest

PACKAGE = Path(__file__).resolve().parent.parent
PACKAGE_XML = PACKAGE / 'package.xml'
SCHEMA = Path(__file__).resolve().parent / 'data' / 'schema' / 'package_format3.xsd'
SCHEMA_URL = 'http://download.ros.org/schema/package_format3.xsd'
XML_SCHEMA_NS = 'http://www.w3.org/2001/XMLSchema'


def schema_problems(xml: bytes) -> list[str]:
    """Return ``line N: message`` for each way ``xml`` breaks package_format3 (none: valid)."""
    try:
        document = etree.fromstring(xml, etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError as error:
        return [f'line {error.lineno}: {error.msg}']
    schema = etree.XMLSchema(etree.parse(str(SCHEMA)))
    if schema.validate(document):
        return []
    return [f'line {e.line}: {e.message}' for e in schema.error_log]


def xml_models(xml: bytes) -> list[dict[str, str]]:
    """Return the attributes of each ``<?xml-model?>`` processing instruction before the root."""
    node = etree.fromstring(xml).getprevious()
    found = []
    while node is not None:
        if isinstance(node, etree._ProcessingInstruction) and node.target == 'xml-model':
            # pseudo-attributes, read as ament_xmllint reads them
            found.insert(0, dict(etree.fromstring(f'<data {node.text}/>').attrib))
        node = node.getprevious()
    return found


def test_package_xml_is_valid_against_package_format3():
    assert schema_problems(PACKAGE_XML.read_bytes()) == []


def test_package_xml_names_the_schema_it_is_checked_against():
    xml = PACKAGE_XML.read_bytes()
    assert xml_models(xml) == [{'href': SCHEMA_URL, 'schematypens': XML_SCHEMA_NS}]
    assert etree.fromstring(xml).get('format') == '3'


BROKEN = [
    ('no licence', '  <license>Apache-2.0</license>\n', '',
     'Expected is one of ( maintainer, license )'),
    ('a bad version', '<version>0.1.0</version>', '<version>0.1</version>', "'0.1'"),
    ('an unknown tag', '<test_depend>python3-pytest</test_depend>',
     '<test_depends>python3-pytest</test_depends>', "'test_depends'"),
    ('a maintainer without email', '<maintainer email="maintainers@manip-kinematics.org">',
     '<maintainer>', "'email' is required"),
    ('a condition with a bad character', '<exec_depend>rclpy</exec_depend>',
     '<exec_depend condition="$ROS_VERSION == 2;">rclpy</exec_depend>', "'condition'"),
    ('ill-formed XML', '</package>', '</packag>', 'mismatch'),
]


@pytest.mark.parametrize(('old', 'new', 'message'), [b[1:] for b in BROKEN],
                         ids=[b[0] for b in BROKEN])
def test_a_broken_package_xml_is_refused_with_the_line(old, new, message):
    text = PACKAGE_XML.read_text(encoding='utf-8')
    assert text.count(old) == 1
    broken = text.replace(old, new)
    line = text[:text.index(old)].count('\n') + 1
    problems = schema_problems(broken.encode())
    assert problems, broken
    assert any(message in p for p in problems), problems
    if new:  # the broken element's own line (a removed one is reported at the next element)
        assert problems[0].startswith(f'line {line}:'), problems


@pytest.mark.linter
@pytest.mark.xmllint
def test_xmllint(monkeypatch):
    """Run ament_xmllint as ament_lint_auto would, where it and ``xmllint`` are installed."""
    try:
        from ament_xmllint.main import main
    except ImportError:
        main = None
    if main is None or shutil.which('xmllint') is None:
        pytest.skip('ament_xmllint and the xmllint binary (libxml2-utils) are not both '
                    'installed: package.xml is checked against the vendored schema instead')
    monkeypatch.chdir(PACKAGE)
    rc = main(argv=[])
    assert rc == 0, 'Found errors'
