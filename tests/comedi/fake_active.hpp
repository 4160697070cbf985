#pragma once

// The first assertion of every test linked with the fake: libcomedi must reach the fake, not
// libc. With hidden interposers (docs/comedi-fake.md, 'Pitfalls', 'Hidden interposers') the
// symbol lookup that libcomedi.so does would find libc's ioctl and comedi_open would fail with
// ENOENT instead; libcomedi.a would still bind to them at link time, so the check below compares
// the dynamic lookup with this executable's own definitions rather than relying on a failure.

#include <dlfcn.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <unistd.h>

#include "fakecomedi.h"

namespace flexctl::testing {

inline void expect_fake_active() {
  ASSERT_EQ(fakecomedi_active(), 1);
  // The four libc functions libcomedi.so imports for the device (open, ioctl, close, fstat)
  // must resolve to the fake's definitions in this executable.
  ASSERT_EQ(dlsym(RTLD_DEFAULT, "open"), reinterpret_cast<void*>(&::open));
  ASSERT_EQ(dlsym(RTLD_DEFAULT, "ioctl"), reinterpret_cast<void*>(&::ioctl));
  ASSERT_EQ(dlsym(RTLD_DEFAULT, "close"), reinterpret_cast<void*>(&::close));
  ASSERT_EQ(dlsym(RTLD_DEFAULT, "fstat"), reinterpret_cast<void*>(&::fstat));
}

}  // namespace flexctl::testing
