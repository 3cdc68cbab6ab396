// printable_utf8: well-formed UTF-8 kept, every other byte shown as \xNN (RFC 3629's table).

#include <gtest/gtest.h>

#include <string>

#include "omnicap/core/text.h"

namespace omnicap {
namespace {

TEST(PrintableUtf8, KeepsWellFormedTextAsItIs) {
  for (const std::string& s : {std::string(""), std::string("cam00 /camera/cam00/image"),
                               std::string("gr\xC3\xBC\xC3\x9F"),  // U+00FC U+00DF
                               std::string("\xE2\x82\xAC"),        // U+20AC
                               std::string("\xF0\x9F\x8E\xA5"),    // U+1F3A5
                               std::string("\xF4\x8F\xBF\xBF"),    // U+10FFFF
                               std::string("tab\tnul\0end", 11)}) {
    EXPECT_EQ(printable_utf8(s), s);
  }
}

TEST(PrintableUtf8, ShowsEveryMalformedByteAsItsHexValue) {
  EXPECT_EQ(printable_utf8("a\xFF"
                           "b"),
            "a\\xFFb");
  EXPECT_EQ(printable_utf8("\x80"), "\\x80");                    // a lone continuation byte
  EXPECT_EQ(printable_utf8("\xC3"), "\\xC3");                    // cut short at the end
  EXPECT_EQ(printable_utf8("\xC0\xAF"), "\\xC0\\xAF");           // overlong '/'
  EXPECT_EQ(printable_utf8("\xE0\x80\xAF"), "\\xE0\\x80\\xAF");  // overlong, three bytes
  EXPECT_EQ(printable_utf8("\xED\xA0\x80"), "\\xED\\xA0\\x80");  // a surrogate, U+D800
  EXPECT_EQ(printable_utf8("\xF4\x90\x80\x80"), "\\xF4\\x90\\x80\\x80");  // above U+10FFFF
  EXPECT_EQ(printable_utf8("\xE2\x82"
                           "x"),
            "\\xE2\\x82x");  // a sequence broken in the middle
  // Every single byte value comes out valid: printable_utf8 of the result changes nothing.
  for (int b = 0; b < 256; ++b) {
    const std::string once = printable_utf8(std::string(1, static_cast<char>(b)));
    EXPECT_EQ(printable_utf8(once), once) << b;
  }
}

}  // namespace
}  // namespace omnicap
