// Regular-file checks, non-blocking reads and the atomic writer (files.h).

#include <merlfit/files.h>

#include <OpenImageIO/imagebuf.h>
#include <gtest/gtest.h>

#include <dirent.h>
#include <fcntl.h>
#include <fstream>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

using namespace merlfit;

namespace {

class FileUtil : public ::testing::Test {
protected:
    void SetUp() override
    {
        char tmpl[] = "/tmp/merlfit-file-util-XXXXXX";
        ASSERT_NE(mkdtemp(tmpl), nullptr);
        dir = tmpl;
    }
    void TearDown() override
    {
        std::string cmd = "rm -rf '" + dir + "'";
        ASSERT_EQ(std::system(cmd.c_str()), 0);
    }
    std::string path(const std::string& name) const { return dir + "/" + name; }
    void put(const std::string& name, const std::string& text) const
    {
        std::ofstream(path(name)) << text;
    }
    std::string get(const std::string& name) const
    {
        std::ifstream in(path(name));
        return std::string(std::istreambuf_iterator<char>(in), {});
    }
    std::vector<std::string> entries() const
    {
        std::vector<std::string> out;
        DIR* d = opendir(dir.c_str());
        while (dirent* e = readdir(d))
            if (std::string(e->d_name) != "." && std::string(e->d_name) != "..")
                out.push_back(e->d_name);
        closedir(d);
        std::sort(out.begin(), out.end());
        return out;
    }
    // Writes `text` through the atomic writer.
    bool write(const std::string& target, const std::string& text, std::string& error)
    {
        return write_file_atomic(
            target, "test",
            [&](const std::string& tmp, std::string& why) {
                std::ofstream out(tmp);
                out << text;
                return bool(out);
            },
            error);
    }
    std::string dir;
};

TEST_F(FileUtil, NamesWhatAnInputIs)
{
    std::string error;
    put("a.txt", "x");
    EXPECT_TRUE(check_input_file(path("a.txt"), "f", error)) << error;

    EXPECT_FALSE(check_input_file(path("none"), "f", error));
    EXPECT_NE(error.find("no such file"), std::string::npos) << error;

    ASSERT_EQ(mkfifo(path("fifo").c_str(), 0600), 0);
    EXPECT_FALSE(check_input_file(path("fifo"), "f", error));
    EXPECT_NE(error.find("FIFO"), std::string::npos) << error;

    EXPECT_FALSE(check_input_file(dir, "f", error));
    EXPECT_NE(error.find("directory"), std::string::npos) << error;

    ASSERT_EQ(symlink("loop", path("loop").c_str()), 0);
    EXPECT_FALSE(check_input_file(path("loop"), "f", error));
    EXPECT_NE(error.find("symbolic link loop"), std::string::npos) << error;

    EXPECT_FALSE(check_input_file(path(std::string(300, 'n')), "f", error));
    EXPECT_NE(error.find("name too long"), std::string::npos) << error;
    std::string deep;
    for (int i = 0; i < 2100; ++i)
        deep += "d/";
    EXPECT_FALSE(check_input_file(deep + "x", "f", error));
    EXPECT_NE(error.find("name too long"), std::string::npos) << error;

    EXPECT_FALSE(check_input_file("/dev/null", "f", error));
    EXPECT_NE(error.find("character device"), std::string::npos) << error;
    EXPECT_EQ(error.rfind("f \"/dev/null\": ", 0), 0u) << error;
}

TEST_F(FileUtil, TextFilesAreBoundedAndNeverBlock)
{
    std::string text, error;
    put("list.txt", "a\nb\n");
    ASSERT_TRUE(read_text_file(path("list.txt"), "f", 100, text, error)) << error;
    EXPECT_EQ(text, "a\nb\n");
    EXPECT_FALSE(read_text_file(path("list.txt"), "f", 3, text, error));
    EXPECT_NE(error.find("more than the 3"), std::string::npos) << error;
    ASSERT_EQ(mkfifo(path("fifo").c_str(), 0600), 0);
    EXPECT_FALSE(read_text_file(path("fifo"), "f", 100, text, error)); // returns at once
    EXPECT_NE(error.find("FIFO"), std::string::npos) << error;
}

// A grey PFM image of w x h pixels of value v.
std::string pfm(int w, int h, float v)
{
    std::string s = "Pf\n" + std::to_string(w) + " " + std::to_string(h) + "\n-1.0\n";
    for (int i = 0; i < w * h; ++i)
        s.append(reinterpret_cast<const char*>(&v), sizeof v);
    return s;
}

TEST_F(FileUtil, ImageFilesAreReadAsTheyAreNow)
{
    // Rewritten with another size between two reads of one process: OIIO's
    // shared cache would give the old size and the read would overflow.
    OIIO::ImageBuf image;
    std::string error;
    put("a.pfm", pfm(1, 2, 0.5f));
    ASSERT_TRUE(read_image_file(path("a.pfm"), "f", image, error)) << error;
    EXPECT_EQ(image.spec().width, 1);
    put("a.pfm", pfm(4, 2, 0.25f));
    ASSERT_TRUE(read_image_file(path("a.pfm"), "f", image, error)) << error;
    EXPECT_EQ(image.spec().width, 4);
    EXPECT_EQ(image.spec().height, 2);
    EXPECT_EQ(image.getchannel(3, 1, 0, 0), 0.25f);

    // A header claiming more pixels than memory holds is refused before reading.
    put("huge.pfm", "Pf\n100000 100000\n-1.0\n");
    EXPECT_FALSE(read_image_file(path("huge.pfm"), "f", image, error));
    EXPECT_NE(error.find("100000x100000x1 image needs about"), std::string::npos) << error;
    ASSERT_EQ(mkfifo(path("fifo.exr").c_str(), 0600), 0);
    EXPECT_FALSE(read_image_file(path("fifo.exr"), "f", image, error));
    EXPECT_NE(error.find("FIFO"), std::string::npos) << error;
    put("bad.exr", "not an image");
    EXPECT_FALSE(read_image_file(path("bad.exr"), "f", image, error));
    EXPECT_EQ(error.rfind("f \"" + path("bad.exr") + "\": ", 0), 0u) << error;
}

TEST_F(FileUtil, AtomicWriteWorksForLongLegalNames)
{
    std::string error;
    const std::string name(255, 'w');
    ASSERT_TRUE(write(path(name), "hello", error)) << error;
    EXPECT_EQ(get(name), "hello");
    EXPECT_EQ(entries(), std::vector<std::string>{name}); // no temporary left
}

TEST_F(FileUtil, AtomicWriteKeepsModeAndSymlink)
{
    std::string error;
    put("real.txt", "old");
    ASSERT_EQ(chmod(path("real.txt").c_str(), 0640), 0);
    ASSERT_EQ(symlink("real.txt", path("link.txt").c_str()), 0);
    ASSERT_TRUE(write(path("link.txt"), "new", error)) << error;
    struct stat st;
    ASSERT_EQ(lstat(path("link.txt").c_str(), &st), 0);
    EXPECT_TRUE(S_ISLNK(st.st_mode));
    ASSERT_EQ(stat(path("real.txt").c_str(), &st), 0);
    EXPECT_EQ(st.st_mode & 07777, 0640u);
    EXPECT_EQ(get("real.txt"), "new");
    // A dangling link gets its file created.
    ASSERT_EQ(symlink("made.txt", path("dangling.txt").c_str()), 0);
    ASSERT_TRUE(write(path("dangling.txt"), "made", error)) << error;
    EXPECT_EQ(get("made.txt"), "made");
}

TEST_F(FileUtil, FailedWriteLeavesTheTargetAndNoTemporary)
{
    std::string error;
    put("out.txt", "keep");
    bool ok = write_file_atomic(
        path("out.txt"), "test",
        [](const std::string& tmp, std::string& why) {
            std::ofstream(tmp) << "half";
            why = "disk on fire";
            return false;
        },
        error);
    EXPECT_FALSE(ok);
    EXPECT_NE(error.find("disk on fire"), std::string::npos) << error;
    EXPECT_EQ(get("out.txt"), "keep");
    EXPECT_EQ(entries(), std::vector<std::string>{"out.txt"});

    ASSERT_EQ(mkfifo(path("fifo.txt").c_str(), 0600), 0);
    EXPECT_FALSE(write(path("fifo.txt"), "x", error));
    EXPECT_NE(error.find("FIFO"), std::string::npos) << error;
    ASSERT_EQ(symlink("loop", path("loop").c_str()), 0);
    EXPECT_FALSE(write(path("loop"), "x", error));
    EXPECT_NE(error.find("symbolic link loop"), std::string::npos) << error;
    EXPECT_FALSE(write(path("nodir/x.txt"), "x", error));
    EXPECT_NE(error.find("cannot create a temporary file"), std::string::npos) << error;
}

TEST_F(FileUtil, TemporariesOfKilledRunsAreCleaned)
{
    std::string error;
    // A temporary of this host made by a process that has exited.
    pid_t child = fork();
    if (child == 0)
        _exit(0);
    ASSERT_GT(child, 0);
    waitpid(child, nullptr, 0);
    // Learn this host's tag from the name pattern by writing, in another
    // directory, through a body that records the temporary's name.
    const std::string other = path("other");
    ASSERT_EQ(mkdir(other.c_str(), 0700), 0);
    std::string tmp_name;
    ASSERT_TRUE(write_file_atomic(
        other + "/first.txt", "test",
        [&](const std::string& tmp, std::string&) {
            tmp_name = tmp.substr(tmp.find_last_of('/') + 1);
            return true;
        },
        error));
    // ".mft-<host>-<pid>-<n>.tmp"
    const std::string host = tmp_name.substr(5, 8);
    const std::string stale = ".mft-" + host + "-" + std::to_string(child) + "-7.tmp";
    const std::string alive = ".mft-" + host + "-" + std::to_string(getppid()) + "-7.tmp";
    put(stale, "stale");
    put(alive, "alive");
    put("unrelated.tmp", "mine");
    // The process's first write into the directory sweeps it.
    ASSERT_TRUE(write(path("second.txt"), "2", error)) << error;
    std::vector<std::string> want = {alive, "other", "second.txt", "unrelated.tmp"};
    std::sort(want.begin(), want.end());
    EXPECT_EQ(entries(), want);
    // The next writes within the minute do not read the directory again (a
    // batch writes thousands of outputs into one): a temporary left meanwhile
    // waits for a later sweep.
    put(stale, "stale");
    ASSERT_TRUE(write(path("third.txt"), "3", error)) << error;
    want.push_back(stale);
    want.push_back("third.txt");
    std::sort(want.begin(), want.end());
    EXPECT_EQ(entries(), want);
}

} // namespace

TEST_F(FileUtil, OutputChecksFindUnwritableTargetsWithoutWriting)
{
    put("plain", "x");
    ASSERT_EQ(mkfifo(path("fifo").c_str(), 0600), 0);
    ASSERT_EQ(mkdir(path("sub").c_str(), 0700), 0);
    std::string error;
    EXPECT_TRUE(check_output_file(path("new.exr"), "f", error)) << error;
    EXPECT_TRUE(check_output_file(path("plain"), "f", error)) << error;
    EXPECT_TRUE(check_output_file(path("a/b/c.exr"), "f", error)) << error; // made when written
    struct stat st;
    EXPECT_NE(stat(path("a").c_str(), &st), 0) << "a check created a directory";
    EXPECT_FALSE(check_output_file(path("fifo"), "f", error));
    EXPECT_NE(error.find("is a FIFO"), std::string::npos) << error;
    EXPECT_FALSE(check_output_file(path("sub"), "f", error));
    EXPECT_NE(error.find("is a directory"), std::string::npos) << error;
    EXPECT_FALSE(check_output_file(path("plain/x/y.exr"), "f", error));
    EXPECT_NE(error.find("cannot create directory \"" + path("plain/x") + "\""), std::string::npos)
        << error;
    EXPECT_FALSE(check_output_file("", "f", error));
    EXPECT_EQ(get("plain"), "x");
}
